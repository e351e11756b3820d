// MISB EG 0104 (the "Predator UAV Basic Universal Metadata Set"): the older form of drone video
// metadata, a universal set whose items carry their own 16-byte SMPTE RP 210 keys and IEEE floating
// values (or a 64-bit time). Key comparison ignores the registry version byte (byte 8), as SMPTE 336
// asks. There is no checksum; a damaged item length is an error, an item of the wrong size is
// dropped and counted.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>

#include "skystitch/klv/klv.h"
#include "skystitch/util/status.h"

namespace skystitch::klv {

// The universal set's own key.
extern const Key kEg0104SetKey;

struct Eg0104 {
  std::optional<uint64_t> time_us;             // user defined (UNIX) time stamp, us since 1970
  std::optional<std::string> episode, platform_designation;
  std::optional<double> platform_heading_deg;  // 0..360 from north
  std::optional<double> platform_pitch_deg;
  std::optional<double> platform_roll_deg;
  std::optional<double> sensor_latitude_deg;   // "device" latitude, longitude, altitude (m, MSL)
  std::optional<double> sensor_longitude_deg;
  std::optional<double> sensor_altitude_m;
  std::optional<double> hfov_deg, vfov_deg;
  std::optional<double> slant_range_m;
  std::optional<double> angle_to_north_deg;    // azimuth of the line of sight, clockwise from north
  std::optional<double> obliquity_deg;         // elevation of the line of sight (negative: below the horizon)
  std::optional<double> sensor_roll_deg;       // rotation of the image about the line of sight
  std::optional<double> frame_center_latitude_deg, frame_center_longitude_deg, frame_center_elevation_m;
  // The image's four corners, latitude and longitude, clockwise from the top left.
  std::optional<std::array<double, 8>> corners_deg;
  int unknown_items = 0;                       // items of other keys (kept out)
  int bad_items = 0;                           // known keys with a value of the wrong size
};

// Whether two keys name the same item (the version byte aside).
bool same_key(const Key& a, const Key& b);

// `packet`: key through the end of the value.
Result<Eg0104> decode_eg0104(std::span<const uint8_t> packet);
// One packet with the items given (IEEE doubles, the time as uint64): for tests and the simulator.
std::vector<uint8_t> encode_eg0104(const Eg0104& values);

}  // namespace skystitch::klv
