#include "skystitch/pipeline/uav_link.h"

#include <optional>

#include "skystitch/klv/st0601.h"
#include "skystitch/klv/uav_set.h"

namespace skystitch {

Result<FramePacket> packet_from_link(const cv::Mat& image, std::span<const uint8_t> klv, double ground_alt_m) {
  if (klv.empty()) return Status::error("no KLV metadata with this frame");
  std::string error;
  std::optional<klv::UavSet> set;
  std::optional<klv::Uas0601> st0601;
  for (const klv::Packet& p : klv::split_packets(klv, &error)) {
    const std::span<const uint8_t> bytes = klv.subspan(p.offset, p.size());
    if (p.key == klv::kUavSetKey) {
      auto s = klv::decode_uav_set(bytes);
      if (!s.ok()) return s.status();
      set = std::move(*s);
    } else if (p.key == klv::kUasLocalSetKey) {
      auto m = klv::decode_0601(bytes);
      if (!m.ok()) return m.status();
      st0601 = std::move(*m);
    }
  }
  if (!set) return Status::error("no skystitch.uav.v1 packet with this frame" + (error.empty() ? "" : " (" + error + ")"));
  FramePacket p;
  p.frame = set->frame;
  p.t_us = static_cast<int64_t>(set->t_us);
  p.image = image;
  p.features = std::move(set->features);
  p.flow_valid = set->flow_valid;
  p.flow_from_frame = set->flow_valid ? set->flow_from_frame : -1;
  for (int k = 0; k < 9; ++k) p.flow_now_from_prev(k / 3, k % 3) = set->flow_now_from_prev[k];
  p.flow_inliers = static_cast<int>(set->flow_inliers);
  TelemetrySample& t = p.telemetry;
  t.frame = p.frame;
  t.t_us = p.t_us;
  if (set->telemetry_valid) {
    t.lat_deg = set->telemetry[0];
    t.lon_deg = set->telemetry[1];
    t.alt_agl_m = set->telemetry[2];
    t.attitude = {set->telemetry[3], set->telemetry[4], set->telemetry[5]};
  } else if (st0601 && st0601->sensor_latitude_deg && st0601->sensor_longitude_deg && st0601->sensor_altitude_m &&
             st0601->platform_roll_deg && st0601->platform_pitch_deg && st0601->platform_heading_deg) {
    t.lat_deg = *st0601->sensor_latitude_deg;
    t.lon_deg = *st0601->sensor_longitude_deg;
    t.alt_agl_m = *st0601->sensor_altitude_m - ground_alt_m;
    t.attitude = {*st0601->platform_roll_deg, *st0601->platform_pitch_deg, *st0601->platform_heading_deg};
  } else {
    return Status::error("frame " + std::to_string(p.frame) + ": no usable telemetry in its KLV");
  }
  return p;
}

}  // namespace skystitch
