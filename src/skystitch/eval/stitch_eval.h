// Quality of a stitched output against the simulator's truth (`skystitch eval`).
//
// The alignment error of a pair (a, b) is the RMS, over a grid of points x of image a whose true
// image in b lies inside b (their true overlap), of |cam_b_from_cam_a(estimated) x - (true) x|,
// pixels of b. It is measured for the pairs the pipeline accepted (their own homographies), for
// every composited pair (from the sources' pano_from_cam, what the viewer sees) and for the
// telemetry priors alone.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct EvalOptions {
  double success_px = 2.0;         // a frame succeeds when its worst composited pair is under this
  int grid = 16;                   // grid x grid points over image a
  double min_true_overlap = 0.05;  // share of the grid in the true overlap for a pair to count
  OptionProblems check() const {
    return OptionProblems()
        .above("success_px", success_px, 0.0)
        .in_range("grid", grid, 2, 256)
        .in_range("min_true_overlap", min_true_overlap, 0.0, 1.0);
  }
};

struct ErrorStats {
  int count = 0;
  double median = 0, p95 = 0, max = 0, mean = 0;
  nlohmann::json to_json() const;
};
ErrorStats error_stats(std::vector<double> values);

// One accepted pair's in-plane rotation at one time: the angle of cam_b_from_cam_a's similarity
// part, estimated and true (paper Fig. 15 plots these over time).
struct RotationSample {
  int64_t t_us = 0;
  std::string a, b;
  double estimated_deg = 0.0;
  double true_deg = 0.0;
};

struct EvalReport {
  int frames = 0;                 // frames of frames.jsonl evaluated
  int frames_with_pairs = 0;      // frames with at least one composited overlapping pair
  ErrorStats accepted;            // per accepted pair, its own homography
  ErrorStats composited;          // per composited overlapping pair
  ErrorStats priors;              // per overlapping pair, telemetry priors alone
  ErrorStats worst_composited;    // per frame, its worst composited pair
  ErrorStats worst_prior;         // per frame, its worst pair under the priors
  double success_rate = 0;        // share of frames_with_pairs whose worst composited pair < success_px
  double prior_success_rate = 0;  // the same for the priors
  int true_pairs = 0;             // overlapping pairs (true overlap >= min_true_overlap), over all frames
  int accepted_pairs = 0;         // of those, accepted by the pipeline
  int sources_stitched = 0, sources_predicted = 0, sources_extrapolated = 0, sources_prior = 0, sources_missing = 0;
  // Inliers against true overlap: per 20 % overlap bin, pairs and mean inliers of the accepted.
  std::vector<int> overlap_bin_pairs, overlap_bin_accepted;
  std::vector<double> overlap_bin_mean_inliers;
  nlohmann::json worst_pairs = nlohmann::json::array();  // the accepted pairs with the largest errors (up to 20)
  // Jitter: per source, the second difference over time of its four image corners in panorama
  // pixels minus the same for the truth, RMS over corners, frames and sources (pixels).
  double jitter_px = 0.0;
  int jitter_samples = 0;  // source-frames with the frame before and after also composited
  // Frame delivery: frames in which every source is composited as stitched (or predicted) with all
  // its overlapping pairs under success_px, and frames that had to drop a source (missing or prior).
  double delivery_rate = 0.0;
  double dropped_rate = 0.0;
  std::vector<RotationSample> rotations;
  nlohmann::json to_json() const;
};

Result<EvalReport> evaluate_stitch(const std::string& scene_dir, const std::string& out_dir, const EvalOptions& options);

// rotation_angles.csv (t_us,a,b,estimated_deg,true_deg) and a PNG plot of up to four pairs.
Status write_rotation_csv(const std::string& path, const std::vector<RotationSample>& rotations);
Status write_rotation_plot(const std::string& path, const std::vector<RotationSample>& rotations);

// The report as a fixed-width table.
std::string format_eval_table(const EvalReport& report, double success_px);

}  // namespace skystitch
