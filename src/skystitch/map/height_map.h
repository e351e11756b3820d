// The map's height raster (issue 15): surface heights from two sources, each interpolated onto a
// grid of its own and then fused.
//  - The rangefinder: each reading is registered onto the map at the point its echo came from (the
//    frame's camera centre, placed by the map, plus the range along the airframe's down axis), its
//    height the flight altitude minus the range's vertical part.
//  - Motion parallax: the ground points the pose graph triangulates from the keyframes' matches.
// Interpolation is a first-order normalised convolution: per cell, a plane fitted to the samples
// by Gaussian-weighted least squares (sigma radius_m / 2), free of the bias a weighted mean has on a
// slope where the samples lie to one side; cells with too little weight near them stay NaN. A
// triangulated point its neighbours contradict is left out first. Both hang from the map's camera
// heights, so they share one datum: the fused raster is their inverse-variance mean. Where both
// exist they check each other: their median difference is reported, and a reading farther than
// `outlier_m` from the parallax (after that difference) is flagged and left out of the fusion.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct HeightSample {
  Eigen::Vector2d en = Eigen::Vector2d::Zero();  // ENU metres
  double height_m = 0.0;                         // ENU up
};

struct HeightMapOptions {
  double gsd_m = 0.25;             // cell size
  double ranger_radius_m = 0.75;   // interpolation reach of a range reading
  double parallax_radius_m = 1.0;  // of a triangulated point
  double ranger_sigma_m = 0.15;    // weights of the fusion (the ranger's first echo reads crests high)
  double parallax_sigma_m = 0.05;  // dense parallax points: 0.06 m RMSE under a hills strip, the ranger 0.13
  double outlier_m = 0.75;  // a reading this far from the parallax height is flagged
  // A triangulated point this far from the plane through its neighbours (within parallax_radius_m;
  // or 3.5 robust sigmas of theirs, if more) is left out: a match slipped along its epipolar line.
  double point_outlier_m = 0.1;
  // Corners tracked per tie for the parallax heights beside its own matched points (0: those only;
  // Mapper::dense_parallax_samples).
  int dense_points = 1500;
  int64_t max_cells = 100'000'000;
  OptionProblems check() const;
};

struct HeightMap {
  // Cell (r, c) covers E = e0 + [c, c + 1) * gsd, N = n0 - [r, r + 1) * gsd; NaN: no height.
  double e0 = 0.0, n0 = 0.0, gsd_m = 0.0;
  cv::Mat ranger, parallax, fused;  // CV_32F
  int64_t ranger_samples = 0, parallax_samples = 0;
  int64_t ranger_flagged = 0;                // readings the parallax contradicts
  int64_t parallax_outliers = 0;             // triangulated points their neighbours contradict
  double parallax_shift_m = 0.0;             // ranger minus parallax at the readings, median (not applied)
  double ranger_vs_parallax_median_m = 0.0;  // |ranger - parallax| at the readings, median
  double ranger_vs_parallax_p95_m = 0.0;
  // The fused raster's height at (E, N) by bilinear interpolation (NaN outside or where missing).
  double fused_at(double e, double n) const;
};

// Builds the rasters over the ENU box (e_min, n_min, e_max, n_max). Fails on a box that needs more
// than max_cells cells.
Result<HeightMap> build_height_map(const std::vector<HeightSample>& ranger,
                                   const std::vector<HeightSample>& parallax, const Eigen::Vector4d& box,
                                   const HeightMapOptions& options);

// A colour picture of heights (turbo colour map between the 2nd and 98th percentiles, transparent
// where NaN) with a legend bar in metres on its right, at most max_px on its longer side; BGRA.
cv::Mat height_picture(const cv::Mat& heights, int max_px = 2048, const std::string& title = "height (m)");

}  // namespace skystitch
