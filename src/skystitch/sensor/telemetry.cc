#include "skystitch/sensor/telemetry.h"

#include <algorithm>
#include <cmath>
#include <fstream>

namespace skystitch {

const char* const kTelemetryCsvHeader = "frame,t_us,lat_deg,lon_deg,alt_agl_m,roll_deg,pitch_deg,yaw_deg";

bool TelemetrySample::is_finite() const {
  return std::isfinite(lat_deg) && std::isfinite(lon_deg) && std::isfinite(alt_agl_m) &&
         std::isfinite(attitude.roll_deg) && std::isfinite(attitude.pitch_deg) &&
         std::isfinite(attitude.yaw_deg);
}

Result<std::vector<TelemetrySample>> read_telemetry_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::error(path + ": cannot open telemetry file");
  std::string line;
  if (!std::getline(in, line)) return Status::error(path + ": empty file, expected header '" +
                                                    std::string(kTelemetryCsvHeader) + "'");
  const std::vector<std::string> header = split_csv_line(trim_field(line));
  const std::vector<std::string> expected = split_csv_line(kTelemetryCsvHeader);
  if (header.size() < expected.size() ||
      !std::equal(expected.begin(), expected.end(), header.begin(),
                  [](const std::string& a, const std::string& b) { return a == trim_field(b); })) {
    return Status::error(path + ":1: header is '" + trim_field(line) + "', expected '" + kTelemetryCsvHeader + "'");
  }
  std::vector<TelemetrySample> samples;
  int line_number = 1;
  while (std::getline(in, line)) {
    ++line_number;
    if (trim_field(line).empty()) continue;
    const std::vector<std::string> f = split_csv_line(line);
    const std::string where = path + ":" + std::to_string(line_number) + ": ";
    if (f.size() < expected.size()) {
      return Status::error(where + "has " + std::to_string(f.size()) + " fields, expected " +
                           std::to_string(expected.size()));
    }
    TelemetrySample s;
    if (!parse_int64(f[0], &s.frame)) return Status::error(where + "field 'frame' is not an integer: '" + f[0] + "'");
    if (!parse_int64(f[1], &s.t_us)) return Status::error(where + "field 't_us' is not an integer: '" + f[1] + "'");
    double* doubles[] = {&s.lat_deg, &s.lon_deg, &s.alt_agl_m, &s.attitude.roll_deg, &s.attitude.pitch_deg,
                         &s.attitude.yaw_deg};
    for (size_t i = 0; i < 6; ++i) {
      if (!parse_double(f[i + 2], doubles[i])) {
        return Status::error(where + "field '" + expected[i + 2] + "' is not a number: '" + f[i + 2] + "'");
      }
    }
    if (!samples.empty() && s.frame <= samples.back().frame) {
      return Status::error(where + "frame " + std::to_string(s.frame) + " does not follow frame " +
                           std::to_string(samples.back().frame));
    }
    samples.push_back(s);
  }
  return samples;
}

void write_telemetry_row(CsvWriter& csv, const TelemetrySample& s) {
  // 1e-10 degrees is about 0.01 mm on the ground: far below any GPS error.
  csv.line("%lld,%lld,%.10f,%.10f,%.4f,%.5f,%.5f,%.5f", static_cast<long long>(s.frame),
           static_cast<long long>(s.t_us), s.lat_deg, s.lon_deg, s.alt_agl_m, s.attitude.roll_deg,
           s.attitude.pitch_deg, s.attitude.yaw_deg);
}

Status write_telemetry_csv(const std::string& path, const std::vector<TelemetrySample>& samples) {
  auto csv = CsvWriter::open(path, kTelemetryCsvHeader);
  if (!csv.ok()) return csv.status();
  for (const TelemetrySample& s : samples) write_telemetry_row(**csv, s);
  return (*csv)->close();
}

}  // namespace skystitch
