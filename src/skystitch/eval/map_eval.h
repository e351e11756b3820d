// `eval` of a map (issue 15): every keyframe of OUT_DIR/map.json against the simulator's truth. For
// a grid of pixels over each keyframe, the ground point the map puts there (the keyframe's placed
// pose, the plane z = 0) against the ground point the true pose sees there, in metres and in map
// pixels (GSD); and where the path ends: the last keyframe's nadir point against the truth, as a
// share of the path's length. Three alignments of the map to the truth, for the three positionings:
// none (GPS: the map is georeferenced), the first keyframe's offset removed (GPS-denied: where the
// map starts is only as good as one fix), and a similarity fitted over the first tenth of the path
// (images only: the map is right up to scale and rotation); and a similarity fitted over the whole
// map, which leaves only its inner distortion. A georeferenced map cannot be closer to the truth
// than the mean of its GPS errors, which the report gives beside it.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "skystitch/util/status.h"

namespace skystitch {

struct MapErrorStats {
  // "none", "start-offset", "start-similarity", "similarity" (fitted over all), "local" (fitted over
  // each keyframe and its three neighbours either side along its path; no end error)
  std::string alignment;
  int points = 0;
  double median_m = 0, p95_m = 0, max_m = 0;
  double median_gsd = 0, p95_gsd = 0;
  double end_error_m = 0;      // the last keyframe's nadir point, per source: the largest
  double end_error_share = 0;  // end_error_m over that source's path length
};

// A height raster of the map (heights.tif, heights_ranger.tif, heights_parallax.tif) against the
// simulated relief, where the map shows the ground (truth_from_map: the map's local alignment), over
// all its cells and over those within under_path_m of the true flight path; georef_rmse_m compares
// every cell with the relief at the position it states instead (the GPS's error included). A map
// of positioning 'images' has heights up to the map's unknown scale: fit_scale fits the truth's
// heights as scale x the map's + offset over the cells first (least squares), and the errors are
// those after the fit.
struct HeightErrorStats {
  std::string raster;
  int64_t cells = 0, under_path = 0;
  double rmse_m = 0, median_abs_m = 0, georef_rmse_m = 0;
  double rmse_under_path_m = 0, median_abs_under_path_m = 0, bias_under_path_m = 0;
  double fitted_scale = 1.0, fitted_offset_m = 0.0;  // fit_scale: truth = scale x map + offset
};

struct MapEvalReport {
  std::string positioning;
  double gsd_m = 0;
  int keyframes = 0, evaluated = 0;
  double path_length_m = 0;       // the longest source's, along its keyframes' true positions
  double gps_error_median_m = 0;  // the keyframes' GPS fixes against their true positions (0: no telemetry)
  std::vector<MapErrorStats> alignments;
  std::vector<HeightErrorStats> heights;  // the rasters the map has
  const MapErrorStats* find(const std::string& alignment) const;
  nlohmann::json to_json() const;
};

Result<std::vector<HeightErrorStats>> evaluate_heights(
    const std::string& scene_dir, const std::string& out_dir,
    const std::function<Eigen::Vector2d(const Eigen::Vector2d&)>& truth_from_map, double under_path_m = 1.0,
    bool fit_scale = false);
Result<MapEvalReport> evaluate_map(const std::string& scene_dir, const std::string& out_dir, int grid = 6);
std::string format_map_eval_table(const MapEvalReport& report);

// Evaluates, prints the table and writes OUT_DIR/map_eval.json; the exit code.
int print_map_eval(const std::string& scene_dir, const std::string& out_dir);

}  // namespace skystitch
