// The simulator's ground truth files (docs/FORMATS.md): truth/uavNN.csv per UAV, truth/objects.csv,
// and truth/scene_truth.json with the texture placement, camera gains and options.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "skystitch/geometry/rotation.h"
#include "skystitch/util/csv.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct TruthSample {
  int64_t frame = 0;
  int64_t t_us = 0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // ENU metres
  Attitude attitude;
  double valid_fraction = 1.0;  // share of pixels that see the texture (the rest are the fill colour)
  Eigen::Matrix3d ground_from_cam = Eigen::Matrix3d::Identity();  // pixels -> ground (E, N) metres
};

extern const char* const kTruthCsvHeader;

Status write_truth_csv(const std::string& path, const std::vector<TruthSample>& samples);

// Appends one truth row to a CSV opened with the truth header.
void write_truth_row(CsvWriter& csv, const TruthSample& sample);
Result<std::vector<TruthSample>> read_truth_csv(const std::string& path);

struct ObjectTruth {
  int object = 0;
  int64_t t_us = 0;
  double e_m = 0, n_m = 0, heading_deg = 0, length_m = 0, width_m = 0;
};
extern const char* const kObjectsCsvHeader;
Status write_objects_csv(const std::string& path, const std::vector<ObjectTruth>& rows);
Result<std::vector<ObjectTruth>> read_objects_csv(const std::string& path);

// truth/scene_truth.json of a scene directory.
Result<nlohmann::json> read_scene_truth(const std::string& scene_dir);

}  // namespace skystitch
