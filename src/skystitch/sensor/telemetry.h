// Flight telemetry as a UAV reports it, one sample per video frame, and its CSV form
// (docs/FORMATS.md: frame,t_us,lat_deg,lon_deg,alt_agl_m,roll_deg,pitch_deg,yaw_deg).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skystitch/geometry/rotation.h"
#include "skystitch/util/csv.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct TelemetrySample {
  int64_t frame = 0;       // video frame index, from 0
  int64_t t_us = 0;        // capture time, microseconds since the UNIX epoch (UTC)
  double lat_deg = 0.0;    // WGS84 latitude as the GPS reports it
  double lon_deg = 0.0;    // WGS84 longitude as the GPS reports it
  double alt_agl_m = 0.0;  // altitude above ground, metres
  Attitude attitude;       // as the flight controller reports it (rotation.h)

  // False when any value is NaN or infinite: the sample carries no usable telemetry and consumers
  // must fall back (the CSV may hold "nan" for a sensor that had no fix).
  bool is_finite() const;
};

// The exact header line of a telemetry CSV.
extern const char* const kTelemetryCsvHeader;

// Reads a telemetry CSV. Fails, naming the file, line and field, on a missing file, a wrong header, a
// short row, text that is not a number, or frames that do not increase. Non-finite values ("nan") are
// accepted and show up in TelemetrySample::is_finite().
Result<std::vector<TelemetrySample>> read_telemetry_csv(const std::string& path);
Status write_telemetry_csv(const std::string& path, const std::vector<TelemetrySample>& samples);

// Appends one telemetry row to a CSV opened with the telemetry header.
void write_telemetry_row(CsvWriter& csv, const TelemetrySample& sample);

}  // namespace skystitch
