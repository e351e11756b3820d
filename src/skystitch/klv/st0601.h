// MISB ST 0601 UAS Datalink Local Set: the per-frame metadata of drone video (STANAG 4609). Only the
// items skystitch writes and reads are typed here; a decoded packet keeps every other item's tag.
// Values are mapped to and from their integer forms as the standard's tables define (for example
// platform pitch: int16, -(2^15-1)..(2^15-1) over +-20 degrees; 0x8000 means "out of range" and
// decodes as absent).
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "skystitch/klv/klv.h"
#include "skystitch/util/status.h"

namespace skystitch::klv {

// The UAS Datalink LS universal key.
extern const Key kUasLocalSetKey;

namespace tag0601 {
constexpr uint64_t kChecksum = 1, kPrecisionTimeStamp = 2, kMissionId = 3, kPlatformHeading = 5, kPlatformPitch = 6,
                   kPlatformRoll = 7, kSensorLatitude = 13, kSensorLongitude = 14, kSensorTrueAltitude = 15,
                   kSensorHfov = 16, kSensorVfov = 17, kSensorRelativeAzimuth = 18, kSensorRelativeElevation = 19,
                   kSensorRelativeRoll = 20, kSlantRange = 21, kFrameCenterLatitude = 23, kFrameCenterLongitude = 24,
                   kFrameCenterElevation = 25, kOffsetCornerLatitude1 = 26,  // 26..33: lat/lon offset pairs
                   kVersion = 65, kCornerLatitude1 = 82,                     // 82..89: lat/lon pairs
                   kPlatformPitchFull = 90, kPlatformRollFull = 91;
}  // namespace tag0601

struct Uas0601 {
  std::optional<uint64_t> precision_time_us;   // tag 2, us since 1970 (UTC)
  std::optional<std::string> mission_id;       // tag 3
  std::optional<double> platform_heading_deg;  // tag 5, 0..360
  std::optional<double> platform_pitch_deg;    // tag 6, +-20
  std::optional<double> platform_roll_deg;     // tag 7, +-50
  std::optional<double> sensor_latitude_deg;   // tag 13, +-90
  std::optional<double> sensor_longitude_deg;  // tag 14, +-180
  std::optional<double> sensor_altitude_m;     // tag 15, -900..19000 (true altitude, MSL)
  std::optional<double> sensor_hfov_deg;       // tag 16, 0..180
  std::optional<double> sensor_vfov_deg;       // tag 17, 0..180
  // The sensor's pointing relative to the platform: azimuth (tag 18, 0..360, clockwise), elevation
  // (tag 19, +-180, negative below the platform's horizontal) and roll (tag 20, 0..360).
  std::optional<double> sensor_relative_azimuth_deg;
  std::optional<double> sensor_relative_elevation_deg;
  std::optional<double> sensor_relative_roll_deg;
  std::optional<double> slant_range_m;               // tag 21, 0..5e6
  std::optional<double> frame_center_latitude_deg;   // tag 23, +-90
  std::optional<double> frame_center_longitude_deg;  // tag 24, +-180
  std::optional<double> frame_center_elevation_m;    // tag 25, -900..19000 (MSL)
  // Tags 26..33: the corners as offsets from the frame centre, +-0.075 degrees (lat, lon pairs).
  std::optional<std::array<double, 8>> corner_offsets_deg;
  std::optional<double> platform_pitch_full_deg;     // tag 90, +-90
  std::optional<double> platform_roll_full_deg;      // tag 91, +-90
  // Tags 82..89: the image's four corners (full latitude, longitude), clockwise from the top left.
  std::optional<std::array<double, 8>> corners_deg;
  std::optional<uint8_t> version;              // tag 65, UAS LS version
  std::vector<uint64_t> other_tags;            // decoded packets: items present but not typed above
};

// The 16-bit checksum of ST 0601: the sum of the bytes as big-endian 16-bit words (even offsets the
// high byte), from the first byte of the key through the checksum item's length byte.
uint16_t checksum_0601(std::span<const uint8_t> bytes);

// One whole packet (key, length, items, checksum last). Values outside their range are clamped.
std::vector<uint8_t> encode_0601(const Uas0601& values);

// `packet`: key through the end of the value. Checks the key, the item structure and the checksum.
Result<Uas0601> decode_0601(std::span<const uint8_t> packet);

}  // namespace skystitch::klv
