// DJI SRT: the subtitle sidecar that DJI aircraft write beside their videos, one subtitle per
// record (per video frame on newer firmware, once a second on older). The firmware generations
// differ; the reader takes all the ones seen in the wild:
// - bracketed key-values: "[latitude: 41.42] [longitude: 2.23] [rel_alt: 1.3 abs_alt: 85.3]",
//   including the old "longtitude" spelling and "<font>" markup;
// - comma-separated: "GPS (lon, lat, n), D 221.2m, H 200.7m, F.PRY (p°, r°, y°), G.PRY (p°, r°, y°)";
// - legacy: "GPS(a,b,alt) BAROMETER:1.9" or "Hb:1.9", with a "HOME(...)" and a date on its own line.
// The legacy GPS(...) form gives no names: most firmware writes longitude first, the Matrice
// firmware (which writes its altitude with an "M") latitude first. A value beyond 90 degrees
// settles the order for the whole file; otherwise the "M" hint does, and the track says which rule
// decided (SrtTrack::coordinate_order).
// Times: the subtitle's range is video time; the date line is the aircraft's clock, which DJI sets to
// the controller's local time (no zone is written), read here as if it were UTC.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "skystitch/sensor/telemetry.h"
#include "skystitch/util/status.h"

namespace skystitch {

// Angles as DJI writes them: pitch, roll, yaw in degrees. Airframe angles are the flight
// controller's; gimbal angles are absolute (pitch from the horizon, yaw from north).
struct SrtAngles {
  double pitch_deg = 0.0;
  double roll_deg = 0.0;
  double yaw_deg = 0.0;
};

struct SrtRecord {
  int64_t index = 0;                // the subtitle's number
  int64_t video_us = 0;             // start of the subtitle in the video (or from the clock when absent)
  std::optional<int64_t> clock_us;  // the date line, microseconds since 1970 read as UTC
  std::optional<double> lat_deg;    // absent when the file says 0,0 (no fix)
  std::optional<double> lon_deg;
  std::optional<double> altitude_m;     // GPS or absolute altitude as written
  std::optional<double> height_m;       // above the take-off point: BAROMETER, H, Hb, rel_alt
  std::optional<SrtAngles> airframe;    // F.PRY
  std::optional<SrtAngles> gimbal;      // G.PRY or gb_pitch/gb_roll/gb_yaw
  std::optional<double> focal_35mm_mm;  // focal_len (tenths of a millimetre, 35 mm equivalent)
};

struct SrtTrack {
  std::vector<SrtRecord> records;  // in video-time order
  std::string format;              // "bracketed", "comma-separated" or "legacy"
  std::string coordinate_order;    // legacy GPS(...): "lon,lat (...)" or "lat,lon (...)" with the rule
  bool has_video_times = false;    // false: video times come from the clock (first record at 0)
  int dropped_blocks = 0;          // subtitles that could not be read (each logged)
  std::vector<std::string> warnings;

  // The record at video time `video_us`, interpolated linearly between its neighbours (yaw the short
  // way round); positions only where both neighbours have them. Nullopt before the first record or
  // more than one record interval after the last.
  std::optional<SrtRecord> at(int64_t video_us) const;
  // The aircraft's clock at video time 0, from the first record with a date line; nullopt: none has.
  std::optional<int64_t> clock_at_video_start() const;
};

// A telemetry row of a record: position, height above the take-off point, the airframe attitude and
// the gimbal (absolute) where given; NaN where the record has none. Time and frame are left 0.
TelemetrySample telemetry_from_srt(const SrtRecord& record);

// Reads a DJI SRT file. Fails, naming the file, when it cannot be read or holds no record with a
// time; unreadable subtitles are dropped, counted and warned about, never guessed.
Result<SrtTrack> read_dji_srt(const std::string& path);
Result<SrtTrack> parse_dji_srt(std::string_view text, const std::string& name);

}  // namespace skystitch
