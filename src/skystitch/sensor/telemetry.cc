#include "skystitch/sensor/telemetry.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace skystitch {

const char* const kTelemetryCsvHeader = "frame,t_us,lat_deg,lon_deg,alt_agl_m,roll_deg,pitch_deg,yaw_deg";

bool TelemetrySample::is_finite() const {
  return std::isfinite(lat_deg) && std::isfinite(lon_deg) && std::isfinite(alt_agl_m) &&
         std::isfinite(attitude.roll_deg) && std::isfinite(attitude.pitch_deg) &&
         std::isfinite(attitude.yaw_deg);
}

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> fields;
  std::string field;
  std::istringstream in(line);
  while (std::getline(in, field, ',')) fields.push_back(field);
  if (!line.empty() && line.back() == ',') fields.emplace_back();
  return fields;
}

namespace {
std::string trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}
}  // namespace

bool parse_double(const std::string& text, double* value) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(t.c_str(), &end);
  if (end != t.c_str() + t.size() || errno == ERANGE) return false;
  *value = v;
  return true;
}

bool parse_int64(const std::string& text, int64_t* value) {
  const std::string t = trim(text);
  if (t.empty()) return false;
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(t.c_str(), &end, 10);
  if (end != t.c_str() + t.size() || errno == ERANGE) return false;
  *value = v;
  return true;
}

Result<std::vector<TelemetrySample>> read_telemetry_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::error(path + ": cannot open telemetry file");
  std::string line;
  if (!std::getline(in, line)) return Status::error(path + ": empty file, expected header '" +
                                                    std::string(kTelemetryCsvHeader) + "'");
  const std::vector<std::string> header = split_csv_line(trim(line));
  const std::vector<std::string> expected = split_csv_line(kTelemetryCsvHeader);
  if (header.size() < expected.size() ||
      !std::equal(expected.begin(), expected.end(), header.begin(),
                  [](const std::string& a, const std::string& b) { return a == trim(b); })) {
    return Status::error(path + ":1: header is '" + trim(line) + "', expected '" + kTelemetryCsvHeader + "'");
  }
  std::vector<TelemetrySample> samples;
  int line_number = 1;
  while (std::getline(in, line)) {
    ++line_number;
    if (trim(line).empty()) continue;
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

Result<std::unique_ptr<TelemetryCsvWriter>> TelemetryCsvWriter::open(const std::string& path) {
  std::FILE* file = std::fopen(path.c_str(), "w");
  if (!file) return Status::error(path + ": cannot write telemetry file");
  std::fprintf(file, "%s\n", kTelemetryCsvHeader);
  return std::unique_ptr<TelemetryCsvWriter>(new TelemetryCsvWriter(path, file));
}

TelemetryCsvWriter::~TelemetryCsvWriter() { close(); }

void TelemetryCsvWriter::write(const TelemetrySample& s) {
  if (!file_) return;
  // 1e-10 degrees is about 0.01 mm on the ground: far below any GPS error.
  std::fprintf(file_, "%lld,%lld,%.10f,%.10f,%.4f,%.5f,%.5f,%.5f\n", static_cast<long long>(s.frame),
               static_cast<long long>(s.t_us), s.lat_deg, s.lon_deg, s.alt_agl_m, s.attitude.roll_deg,
               s.attitude.pitch_deg, s.attitude.yaw_deg);
}

Status TelemetryCsvWriter::close() {
  if (!file_) return Status();
  const bool ok = std::ferror(file_) == 0 && std::fclose(file_) == 0;
  file_ = nullptr;
  return ok ? Status() : Status::error(path_ + ": write failed");
}

Status write_telemetry_csv(const std::string& path, const std::vector<TelemetrySample>& samples) {
  auto writer = TelemetryCsvWriter::open(path);
  if (!writer.ok()) return writer.status();
  for (const TelemetrySample& s : samples) (*writer)->write(s);
  return (*writer)->close();
}

}  // namespace skystitch
