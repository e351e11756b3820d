#include "skystitch/sim/truth.h"

#include <filesystem>
#include <fstream>


namespace skystitch {

const char* const kTruthCsvHeader =
    "frame,t_us,e_m,n_m,u_m,roll_deg,pitch_deg,yaw_deg,valid_frac,g00,g01,g02,g10,g11,g12,g20,g21,g22";
const char* const kObjectsCsvHeader = "object,t_us,e_m,n_m,heading_deg,length_m,width_m";

namespace {

// Reads a CSV of numbers with an exact header; calls row(fields, where) for each data line.
template <typename RowFn>
Status read_numeric_csv(const std::string& path, const char* header, RowFn row) {
  std::ifstream in(path);
  if (!in) return Status::error(path + ": cannot open");
  std::string line;
  if (!std::getline(in, line) || line.rfind(header, 0) != 0) {
    return Status::error(path + ":1: header must be '" + std::string(header) + "'");
  }
  const size_t columns = split_csv_line(header).size();
  int line_number = 1;
  while (std::getline(in, line)) {
    ++line_number;
    if (line.empty() || line == "\r") continue;
    const std::vector<std::string> f = split_csv_line(line);
    const std::string where = path + ":" + std::to_string(line_number) + ": ";
    if (f.size() < columns) return Status::error(where + "expected " + std::to_string(columns) + " fields");
    std::vector<double> values(columns);
    for (size_t i = 0; i < columns; ++i) {
      if (!parse_double(f[i], &values[i])) return Status::error(where + "field " + std::to_string(i + 1) + " is not a number");
    }
    if (Status s = row(values, where); !s) return s;
  }
  return Status();
}

}  // namespace

void write_truth_row(CsvWriter& csv, const TruthSample& s) {
  // 17 significant digits: the homography round-trips exactly.
  const Eigen::Matrix3d& g = s.ground_from_cam;
  csv.line("%lld,%lld,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f,%.6f,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g",
           static_cast<long long>(s.frame), static_cast<long long>(s.t_us), s.position.x(), s.position.y(),
           s.position.z(), s.attitude.roll_deg, s.attitude.pitch_deg, s.attitude.yaw_deg, s.valid_fraction, g(0, 0),
           g(0, 1), g(0, 2), g(1, 0), g(1, 1), g(1, 2), g(2, 0), g(2, 1), g(2, 2));
}

Status write_truth_csv(const std::string& path, const std::vector<TruthSample>& samples) {
  auto csv = CsvWriter::open(path, kTruthCsvHeader);
  if (!csv.ok()) return csv.status();
  for (const TruthSample& s : samples) write_truth_row(**csv, s);
  return (*csv)->close();
}

Result<std::vector<TruthSample>> read_truth_csv(const std::string& path) {
  std::vector<TruthSample> samples;
  Status s = read_numeric_csv(path, kTruthCsvHeader, [&](const std::vector<double>& v, const std::string&) {
    TruthSample t;
    t.frame = static_cast<int64_t>(v[0]);
    t.t_us = static_cast<int64_t>(v[1]);
    t.position = {v[2], v[3], v[4]};
    t.attitude = {v[5], v[6], v[7]};
    t.valid_fraction = v[8];
    for (int i = 0; i < 9; ++i) t.ground_from_cam(i / 3, i % 3) = v[9 + static_cast<size_t>(i)];
    samples.push_back(t);
    return Status();
  });
  if (!s) return s;
  return samples;
}

Status write_objects_csv(const std::string& path, const std::vector<ObjectTruth>& rows) {
  auto csv = CsvWriter::open(path, kObjectsCsvHeader);
  if (!csv.ok()) return csv.status();
  for (const ObjectTruth& o : rows) {
    (*csv)->line("%d,%lld,%.6f,%.6f,%.4f,%.3f,%.3f", o.object, static_cast<long long>(o.t_us), o.e_m, o.n_m,
                 o.heading_deg, o.length_m, o.width_m);
  }
  return (*csv)->close();
}

Result<std::vector<ObjectTruth>> read_objects_csv(const std::string& path) {
  std::vector<ObjectTruth> rows;
  Status s = read_numeric_csv(path, kObjectsCsvHeader, [&](const std::vector<double>& v, const std::string&) {
    rows.push_back({static_cast<int>(v[0]), static_cast<int64_t>(v[1]), v[2], v[3], v[4], v[5], v[6]});
    return Status();
  });
  if (!s) return s;
  return rows;
}

Result<nlohmann::json> read_scene_truth(const std::string& scene_dir) {
  const std::string path = (std::filesystem::path(scene_dir) / "truth" / "scene_truth.json").string();
  std::ifstream in(path);
  if (!in) return Status::error(path + ": cannot open (not a simulated scene?)");
  try {
    nlohmann::json j;
    in >> j;
    return j;
  } catch (const nlohmann::json::exception& e) {
    return Status::error(path + ": not valid JSON: " + e.what());
  }
}

}  // namespace skystitch
