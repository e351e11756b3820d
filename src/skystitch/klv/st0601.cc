#include "skystitch/klv/st0601.h"

#include <algorithm>
#include <cmath>

namespace skystitch::klv {

const Key kUasLocalSetKey = {0x06, 0x0E, 0x2B, 0x34, 0x02, 0x0B, 0x01, 0x01,
                             0x0E, 0x01, 0x03, 0x01, 0x01, 0x00, 0x00, 0x00};

namespace {

// An item mapped linearly onto an integer: value = offset + span * raw / steps.
struct Mapping {
  int bytes;
  bool is_signed;
  double lo, hi;
};

constexpr Mapping kHeading{2, false, 0.0, 360.0};
constexpr Mapping kPitch{2, true, -20.0, 20.0};
constexpr Mapping kRoll{2, true, -50.0, 50.0};
constexpr Mapping kLatitude{4, true, -90.0, 90.0};
constexpr Mapping kLongitude{4, true, -180.0, 180.0};
constexpr Mapping kAltitude{2, false, -900.0, 19000.0};
constexpr Mapping kFov{2, false, 0.0, 180.0};
constexpr Mapping kRelativeAngle{4, false, 0.0, 360.0};
constexpr Mapping kRelativeElevation{4, true, -180.0, 180.0};
constexpr Mapping kSlantRange{4, false, 0.0, 5e6};
constexpr Mapping kCornerOffset{2, true, -0.075, 0.075};
constexpr Mapping kFullAngle{4, true, -90.0, 90.0};

// The plain mapped items: tag, mapping, field.
struct MappedItem {
  uint64_t tag;
  const Mapping* mapping;
  std::optional<double> Uas0601::*field;
};
const MappedItem kMapped[] = {
    {tag0601::kPlatformHeading, &kHeading, &Uas0601::platform_heading_deg},
    {tag0601::kPlatformPitch, &kPitch, &Uas0601::platform_pitch_deg},
    {tag0601::kPlatformRoll, &kRoll, &Uas0601::platform_roll_deg},
    {tag0601::kSensorLatitude, &kLatitude, &Uas0601::sensor_latitude_deg},
    {tag0601::kSensorLongitude, &kLongitude, &Uas0601::sensor_longitude_deg},
    {tag0601::kSensorTrueAltitude, &kAltitude, &Uas0601::sensor_altitude_m},
    {tag0601::kSensorHfov, &kFov, &Uas0601::sensor_hfov_deg},
    {tag0601::kSensorVfov, &kFov, &Uas0601::sensor_vfov_deg},
    {tag0601::kSensorRelativeAzimuth, &kRelativeAngle, &Uas0601::sensor_relative_azimuth_deg},
    {tag0601::kSensorRelativeElevation, &kRelativeElevation, &Uas0601::sensor_relative_elevation_deg},
    {tag0601::kSensorRelativeRoll, &kRelativeAngle, &Uas0601::sensor_relative_roll_deg},
    {tag0601::kSlantRange, &kSlantRange, &Uas0601::slant_range_m},
    {tag0601::kFrameCenterLatitude, &kLatitude, &Uas0601::frame_center_latitude_deg},
    {tag0601::kFrameCenterLongitude, &kLongitude, &Uas0601::frame_center_longitude_deg},
    {tag0601::kFrameCenterElevation, &kAltitude, &Uas0601::frame_center_elevation_m},
    {tag0601::kPlatformPitchFull, &kFullAngle, &Uas0601::platform_pitch_full_deg},
    {tag0601::kPlatformRollFull, &kFullAngle, &Uas0601::platform_roll_full_deg},
};

// Signed items use -(2^(n-1)-1)..(2^(n-1)-1), so that the most negative integer is free to mean
// "out of range"; unsigned items use 0..2^n-1.
double steps(const Mapping& m) {
  const double full = std::ldexp(1.0, 8 * m.bytes);
  return m.is_signed ? full - 2.0 : full - 1.0;
}

void append_mapped(uint64_t tag, const Mapping& m, double value, std::vector<uint8_t>* out) {
  value = std::clamp(value, m.lo, m.hi);
  const double s = steps(m);
  uint64_t raw;
  if (m.is_signed) {
    const int64_t v = std::llround((value - 0.5 * (m.lo + m.hi)) * s / (m.hi - m.lo));
    raw = static_cast<uint64_t>(v);
  } else {
    raw = static_cast<uint64_t>(std::llround((value - m.lo) * s / (m.hi - m.lo)));
  }
  append_ber_oid(tag, out);
  append_ber_length(static_cast<size_t>(m.bytes), out);
  append_uint(raw, m.bytes, out);
}

std::optional<double> read_mapped(const Mapping& m, std::span<const uint8_t> v) {
  if (v.size() != static_cast<size_t>(m.bytes)) return std::nullopt;
  const double s = steps(m);
  if (m.is_signed) {
    const int64_t raw = read_int(v);
    if (raw == -(int64_t{1} << (8 * m.bytes - 1))) return std::nullopt;  // "out of range"
    return 0.5 * (m.lo + m.hi) + static_cast<double>(raw) * (m.hi - m.lo) / s;
  }
  return m.lo + static_cast<double>(read_uint(v)) * (m.hi - m.lo) / s;
}

// Corners (full or as offsets): value k of an array of eight, NaN where an item is missing.
void set_corner(std::optional<std::array<double, 8>>* corners, int k, std::optional<double> d) {
  if (!*corners) {
    *corners = std::array<double, 8>{};
    (*corners)->fill(std::nan(""));
  }
  (**corners)[static_cast<size_t>(k)] = d.value_or(std::nan(""));
}

// The items the switch of decode_0601 leaves: mapped values, corners, and the ones kept by tag.
void decode_other(uint64_t tag, std::span<const uint8_t> v, Uas0601* out) {
  for (const MappedItem& m : kMapped) {
    if (m.tag != tag) continue;
    out->*m.field = read_mapped(*m.mapping, v);
    return;
  }
  if (tag >= tag0601::kCornerLatitude1 && tag < tag0601::kCornerLatitude1 + 8) {
    const int k = static_cast<int>(tag - tag0601::kCornerLatitude1);
    set_corner(&out->corners_deg, k, read_mapped(k % 2 == 0 ? kLatitude : kLongitude, v));
  } else if (tag >= tag0601::kOffsetCornerLatitude1 && tag < tag0601::kOffsetCornerLatitude1 + 8) {
    set_corner(&out->corner_offsets_deg, static_cast<int>(tag - tag0601::kOffsetCornerLatitude1),
               read_mapped(kCornerOffset, v));
  } else {
    out->other_tags.push_back(tag);
  }
}

}  // namespace

uint16_t checksum_0601(std::span<const uint8_t> bytes) {
  uint16_t sum = 0;
  for (size_t i = 0; i < bytes.size(); ++i) sum = static_cast<uint16_t>(sum + (bytes[i] << (i % 2 == 0 ? 8 : 0)));
  return sum;
}

std::vector<uint8_t> encode_0601(const Uas0601& v) {
  std::vector<uint8_t> items;
  if (v.precision_time_us) {
    append_ber_oid(tag0601::kPrecisionTimeStamp, &items);
    append_ber_length(8, &items);
    append_uint(*v.precision_time_us, 8, &items);
  }
  if (v.mission_id) {
    const std::string id = v.mission_id->substr(0, 127);
    append_ber_oid(tag0601::kMissionId, &items);
    append_ber_length(id.size(), &items);
    items.insert(items.end(), id.begin(), id.end());
  }
  for (const MappedItem& m : kMapped)
    if (const std::optional<double>& d = v.*m.field) append_mapped(m.tag, *m.mapping, *d, &items);
  if (v.version) {
    append_ber_oid(tag0601::kVersion, &items);
    append_ber_length(1, &items);
    items.push_back(*v.version);
  }
  if (v.corners_deg) {
    for (int k = 0; k < 8; ++k)
      append_mapped(tag0601::kCornerLatitude1 + k, k % 2 == 0 ? kLatitude : kLongitude, (*v.corners_deg)[k], &items);
  }
  if (v.corner_offsets_deg) {
    for (int k = 0; k < 8; ++k)
      append_mapped(tag0601::kOffsetCornerLatitude1 + k, kCornerOffset, (*v.corner_offsets_deg)[k], &items);
  }
  std::vector<uint8_t> out(kUasLocalSetKey.begin(), kUasLocalSetKey.end());
  append_ber_length(items.size() + 4, &out);  // + the checksum item
  out.insert(out.end(), items.begin(), items.end());
  out.push_back(static_cast<uint8_t>(tag0601::kChecksum));
  out.push_back(2);
  append_uint(checksum_0601(out), 2, &out);
  return out;
}

Result<Uas0601> decode_0601(std::span<const uint8_t> packet) {
  auto set = open_local_set(packet, kUasLocalSetKey, "ST 0601");
  if (!set.ok()) return set.status();
  const size_t pos = set->value_offset;
  const std::span<const uint8_t> value = set->value;
  Uas0601 out;
  bool checksum_seen = false;
  for (const Item& it : set->items) {
    const std::span<const uint8_t> v = value.subspan(it.value_offset, it.length);
    switch (it.tag) {
      case tag0601::kChecksum: {
        if (it.length != 2) return Status::error("ST 0601: checksum item is not 2 bytes");
        const uint16_t expected = checksum_0601(packet.first(pos + it.value_offset));
        const uint16_t got = static_cast<uint16_t>(read_uint(v));
        if (expected != got)
          return Status::error("ST 0601: checksum mismatch (packet says " + std::to_string(got) + ", bytes give " +
                               std::to_string(expected) + ")");
        checksum_seen = true;
        break;
      }
      case tag0601::kPrecisionTimeStamp:
        if (it.length == 8) out.precision_time_us = read_uint(v);
        break;
      case tag0601::kMissionId: out.mission_id = std::string(v.begin(), v.end()); break;
      case tag0601::kVersion:
        if (it.length == 1) out.version = v[0];
        break;
      default:
        decode_other(it.tag, v, &out);
    }
  }
  if (!checksum_seen) return Status::error("ST 0601: no checksum item");
  return out;
}

}  // namespace skystitch::klv
