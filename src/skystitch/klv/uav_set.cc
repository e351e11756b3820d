#include "skystitch/klv/uav_set.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

namespace skystitch::klv {

const Key kUavSetKey = {'s', 'k', 'y', 's', 't', 'i', 't', 'c', 'h', '.', 'u', 'a', 'v', '.', 'v', '1'};

namespace {

enum : uint64_t { kCrc = 1, kFrame = 2, kTime = 3, kFeatures = 4, kFlow = 5, kFlowInliers = 6, kTelemetry = 7, kChunk = 8, kWallTime = 9,
                  kGimbal = 10, kAccuracy = 11 };

void append_item(uint64_t tag, std::span<const uint8_t> value, std::vector<uint8_t>* out) {
  append_ber_oid(tag, out);
  append_ber_length(value.size(), out);
  out->insert(out->end(), value.begin(), value.end());
}

std::vector<uint8_t> be(uint64_t v, int bytes) {
  std::vector<uint8_t> b;
  append_uint(v, bytes, &b);
  return b;
}

}  // namespace

uint32_t crc32(std::span<const uint8_t> bytes) {
  static const auto table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (uint8_t b : bytes) c = table[(c ^ b) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

std::vector<uint8_t> encode_uav_set(const UavSet& s) {
  std::vector<uint8_t> items;
  append_item(kFrame, be(static_cast<uint64_t>(s.frame), 8), &items);
  append_item(kTime, be(s.t_us, 8), &items);
  if (s.chunk_index >= 0) {
    std::vector<uint8_t> c = be(static_cast<uint64_t>(s.chunk_index), 2);
    append_uint(static_cast<uint64_t>(s.chunk_count), 2, &c);
    append_item(kChunk, c, &items);
  }
  if (s.chunk_index != UavSet::kHeaderChunk) append_item(kFeatures, s.features, &items);
  if (s.wall_us != 0) append_item(kWallTime, be(s.wall_us, 8), &items);
  if (s.flow_valid) {
    std::vector<uint8_t> flow = be(static_cast<uint64_t>(s.flow_from_frame), 8);
    for (double d : s.flow_now_from_prev) append_uint(std::bit_cast<uint64_t>(d), 8, &flow);
    append_item(kFlow, flow, &items);
    append_item(kFlowInliers, be(s.flow_inliers, 4), &items);
  }
  if (s.telemetry_valid) {
    std::vector<uint8_t> t;
    for (double d : s.telemetry) append_uint(std::bit_cast<uint64_t>(d), 8, &t);
    append_item(kTelemetry, t, &items);
  }
  if (s.gimbal_mode != 0) {
    std::vector<uint8_t> g{s.gimbal_mode};
    for (double d : s.gimbal) append_uint(std::bit_cast<uint64_t>(d), 8, &g);
    append_item(kGimbal, g, &items);
  }
  if (std::isfinite(s.h_acc_m) || std::isfinite(s.range_m)) {
    std::vector<uint8_t> a = be(std::bit_cast<uint64_t>(s.h_acc_m), 8);
    append_uint(std::bit_cast<uint64_t>(s.range_m), 8, &a);
    append_item(kAccuracy, a, &items);
  }
  std::vector<uint8_t> out(kUavSetKey.begin(), kUavSetKey.end());
  append_ber_length(items.size() + 6, &out);
  out.insert(out.end(), items.begin(), items.end());
  out.push_back(static_cast<uint8_t>(kCrc));
  out.push_back(4);
  append_uint(crc32(out), 4, &out);
  return out;
}

Result<UavSet> decode_uav_set(std::span<const uint8_t> packet) {
  auto set = open_local_set(packet, kUavSetKey, "skystitch UAV set");
  if (!set.ok()) return set.status();
  const size_t pos = set->value_offset;
  const std::span<const uint8_t> value = set->value;
  UavSet out;
  bool crc_ok = false, have_frame = false, have_features = false;
  for (const Item& it : set->items) {
    const std::span<const uint8_t> v = value.subspan(it.value_offset, it.length);
    switch (it.tag) {
      case kCrc:
        if (it.length != 4) return Status::error("skystitch UAV set: CRC item is not 4 bytes");
        if (crc32(packet.first(pos + it.value_offset)) != static_cast<uint32_t>(read_uint(v)))
          return Status::error("skystitch UAV set: CRC mismatch (damaged packet)");
        crc_ok = true;
        break;
      case kFrame:
        if (it.length != 8) return Status::error("skystitch UAV set: frame item is not 8 bytes");
        out.frame = read_int(v);
        have_frame = true;
        break;
      case kTime:
        if (it.length != 8) return Status::error("skystitch UAV set: time item is not 8 bytes");
        out.t_us = read_uint(v);
        break;
      case kFeatures:
        out.features.assign(v.begin(), v.end());
        have_features = true;
        break;
      case kFlow:
        if (it.length != 80) return Status::error("skystitch UAV set: flow item is not 80 bytes");
        out.flow_from_frame = read_int(v.first(8));
        for (int k = 0; k < 9; ++k) out.flow_now_from_prev[k] = std::bit_cast<double>(read_uint(v.subspan(8 + 8 * k, 8)));
        out.flow_valid = true;
        break;
      case kFlowInliers:
        if (it.length != 4) return Status::error("skystitch UAV set: inliers item is not 4 bytes");
        out.flow_inliers = static_cast<uint32_t>(read_uint(v));
        break;
      case kTelemetry:
        if (it.length != 48) return Status::error("skystitch UAV set: telemetry item is not 48 bytes");
        for (int k = 0; k < 6; ++k) out.telemetry[k] = std::bit_cast<double>(read_uint(v.subspan(8 * k, 8)));
        out.telemetry_valid = true;
        break;
      case kChunk:
        if (it.length != 4) return Status::error("skystitch UAV set: chunk item is not 4 bytes");
        out.chunk_index = static_cast<int>(read_uint(v.first(2)));
        out.chunk_count = static_cast<int>(read_uint(v.subspan(2, 2)));
        break;
      case kWallTime:
        if (it.length != 8) return Status::error("skystitch UAV set: wall time item is not 8 bytes");
        out.wall_us = read_uint(v);
        break;
      case kGimbal:
        if (it.length != 25) return Status::error("skystitch UAV set: gimbal item is not 25 bytes");
        if (v[0] > 2) return Status::error("skystitch UAV set: unknown gimbal mode " + std::to_string(v[0]));
        out.gimbal_mode = v[0];
        for (int k = 0; k < 3; ++k) out.gimbal[k] = std::bit_cast<double>(read_uint(v.subspan(1 + 8 * k, 8)));
        break;
      case kAccuracy:
        if (it.length != 16) return Status::error("skystitch UAV set: accuracy item is not 16 bytes");
        out.h_acc_m = std::bit_cast<double>(read_uint(v.first(8)));
        out.range_m = std::bit_cast<double>(read_uint(v.subspan(8, 8)));
        break;
      default: break;  // a newer writer's item: skipped
    }
  }
  if (!crc_ok) return Status::error("skystitch UAV set: no CRC item");
  if (!have_frame) return Status::error("skystitch UAV set: frame missing");
  if (!have_features && out.chunk_index != UavSet::kHeaderChunk)
    return Status::error("skystitch UAV set: features missing");
  if (out.chunk_index >= 0 && out.chunk_index != UavSet::kHeaderChunk && out.chunk_index >= out.chunk_count)
    return Status::error("skystitch UAV set: chunk " + std::to_string(out.chunk_index) + " of " +
                         std::to_string(out.chunk_count));
  return out;
}

}  // namespace skystitch::klv
