#include "skystitch/pipeline/uav_link.h"

#include <algorithm>
#include <map>
#include <optional>

#include "skystitch/feature/feature_set.h"
#include "skystitch/klv/uav_set.h"

namespace skystitch {

std::vector<std::vector<uint8_t>> link_units(const FramePacket& p, const klv::Uas0601& st0601, uint64_t wall_us,
                                             int features_per_chunk) {
  features_per_chunk = std::max(1, features_per_chunk);
  std::vector<std::vector<uint8_t>> units;
  units.push_back(klv::encode_0601(st0601));
  FeatureSet features;
  if (!p.features.empty()) {
    auto f = deserialize_features(p.features);
    if (f.ok()) features = std::move(*f);
  }
  const int n = static_cast<int>(features.size());
  const int chunks = (n + features_per_chunk - 1) / features_per_chunk;
  klv::UavSet header;
  header.frame = p.frame;
  header.t_us = static_cast<uint64_t>(p.t_us);
  header.flow_valid = p.flow_valid;
  header.flow_from_frame = p.flow_from_frame;
  for (int k = 0; k < 9; ++k) header.flow_now_from_prev[k] = p.flow_now_from_prev(k / 3, k % 3);
  header.flow_inliers = static_cast<uint32_t>(std::max(0, p.flow_inliers));
  const TelemetrySample& t = p.telemetry;
  header.telemetry_valid = t.is_finite();
  header.telemetry = {t.lat_deg, t.lon_deg, t.alt_agl_m, t.attitude.roll_deg, t.attitude.pitch_deg, t.attitude.yaw_deg};
  header.chunk_index = klv::UavSet::kHeaderChunk;
  header.chunk_count = chunks;
  header.wall_us = wall_us;
  units.push_back(klv::encode_uav_set(header));
  for (int c = 0; c < chunks; ++c) {
    const int begin = c * features_per_chunk, end = std::min(n, begin + features_per_chunk);
    FeatureSet part;
    part.image_width = features.image_width;
    part.image_height = features.image_height;
    part.keypoints.assign(features.keypoints.begin() + begin, features.keypoints.begin() + end);
    part.descriptors = features.descriptors.rowRange(begin, end).clone();
    klv::UavSet chunk;
    chunk.frame = p.frame;
    chunk.t_us = header.t_us;
    chunk.chunk_index = c;
    chunk.chunk_count = chunks;
    chunk.features = serialize_features(part);
    units.push_back(klv::encode_uav_set(chunk));
  }
  return units;
}

Result<FramePacket> packet_from_link(const cv::Mat& image, std::span<const std::vector<uint8_t>> units,
                                     double ground_alt_m, LinkReport* report) {
  LinkReport local;
  LinkReport& r = report != nullptr ? *report : local;
  r = LinkReport{};
  r.units = static_cast<int>(units.size());
  if (units.empty()) return Status::error("no KLV metadata with this picture");
  std::optional<klv::UavSet> header;
  std::optional<klv::Uas0601> st0601;
  std::map<int, FeatureSet> chunks;  // by index: in the node's order
  int64_t frame = -1;
  uint64_t t_us = 0;
  std::string last_error;
  for (const std::vector<uint8_t>& unit : units) {
    std::string error;
    const std::vector<klv::Packet> packets = klv::split_packets(unit, &error);
    if (packets.size() != 1 || !error.empty()) {
      ++r.damaged_units;
      last_error = error.empty() ? "a KLV unit holds " + std::to_string(packets.size()) + " packets" : error;
      continue;
    }
    const std::span<const uint8_t> bytes(unit);
    if (packets[0].key == klv::kUasLocalSetKey) {
      auto m = klv::decode_0601(bytes);
      if (!m.ok()) {
        ++r.damaged_units;
        last_error = m.status().message();
        continue;
      }
      st0601 = std::move(*m);
      continue;
    }
    if (packets[0].key != klv::kUavSetKey) {
      ++r.damaged_units;  // a damaged key, or another sender's metadata: not ours to read
      last_error = "unknown KLV key";
      continue;
    }
    auto s = klv::decode_uav_set(bytes);
    if (!s.ok()) {
      ++r.damaged_units;
      last_error = s.status().message();
      continue;
    }
    if (frame >= 0 && (s->frame != frame || s->t_us != t_us)) {
      ++r.damaged_units;  // packets of two frames under one picture: keep the first frame's
      last_error = "KLV packets of two frames with one picture";
      continue;
    }
    frame = s->frame;
    t_us = s->t_us;
    if (s->chunk_index < 0) {  // a whole frame in one packet (no chunking)
      header = *s;
      auto f = deserialize_features(s->features);
      if (f.ok()) chunks[0] = std::move(*f);
      r.chunks_expected = 1;
    } else if (s->chunk_index == klv::UavSet::kHeaderChunk) {
      header = *s;
      r.chunks_expected = s->chunk_count;
    } else {
      r.chunks_expected = s->chunk_count;
      auto f = deserialize_features(s->features);
      if (!f.ok()) {
        ++r.damaged_units;
        continue;
      }
      chunks[s->chunk_index] = std::move(*f);
    }
  }
  r.header = header.has_value();
  r.st0601 = st0601.has_value();
  r.chunks_received = static_cast<int>(chunks.size());
  if (header) r.wall_us = header->wall_us;
  if (frame < 0)
    return Status::error("no skystitch packet of this frame arrived intact" + (last_error.empty() ? "" : " (" + last_error + ")"));

  FramePacket p;
  p.frame = frame;
  p.t_us = static_cast<int64_t>(t_us);
  p.image = image;
  if (!chunks.empty()) {
    FeatureSet all;
    all.image_width = chunks.begin()->second.image_width;
    all.image_height = chunks.begin()->second.image_height;
    std::vector<cv::Mat> rows;
    for (auto& [index, f] : chunks) {
      if (f.image_width != all.image_width || f.image_height != all.image_height) continue;
      all.keypoints.insert(all.keypoints.end(), f.keypoints.begin(), f.keypoints.end());
      if (!f.descriptors.empty()) rows.push_back(f.descriptors);
    }
    if (!rows.empty()) cv::vconcat(rows, all.descriptors);
    if (all.check()) p.features = serialize_features(all);
  }
  if (header && header->flow_valid) {
    p.flow_valid = true;
    p.flow_from_frame = header->flow_from_frame;
    for (int k = 0; k < 9; ++k) p.flow_now_from_prev(k / 3, k % 3) = header->flow_now_from_prev[k];
    p.flow_inliers = static_cast<int>(header->flow_inliers);
  }
  TelemetrySample& t = p.telemetry;
  t.frame = p.frame;
  t.t_us = p.t_us;
  if (header && header->telemetry_valid) {
    t.lat_deg = header->telemetry[0];
    t.lon_deg = header->telemetry[1];
    t.alt_agl_m = header->telemetry[2];
    t.attitude = {header->telemetry[3], header->telemetry[4], header->telemetry[5]};
  } else if (st0601 && st0601->sensor_latitude_deg && st0601->sensor_longitude_deg && st0601->sensor_altitude_m &&
             st0601->platform_roll_deg && st0601->platform_pitch_deg && st0601->platform_heading_deg) {
    t.lat_deg = *st0601->sensor_latitude_deg;
    t.lon_deg = *st0601->sensor_longitude_deg;
    t.alt_agl_m = *st0601->sensor_altitude_m - ground_alt_m;
    t.attitude = {*st0601->platform_roll_deg, *st0601->platform_pitch_deg, *st0601->platform_heading_deg};
  } else {
    return Status::error("frame " + std::to_string(p.frame) + ": no usable telemetry arrived with it");
  }
  return p;
}

}  // namespace skystitch
