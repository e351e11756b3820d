// Sub-pixel refinement of a pair's homography. ORB keypoints sit on a pyramid's integer grid, so
// RANSAC on them leaves errors near a pixel; this stage re-measures correspondences by pyramidal
// Lucas-Kanade between image i and image j warped into i by the current homography (where only a
// sub-pixel residual shift is left, the regime in which LK is unbiased), keeps those that track
// forward and backward consistently, and re-solves the homography by least squares.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/util/options.h"

namespace skystitch {

struct SubpixelOptions {
  bool enabled = true;
  int every_k_frames = 1;              // refine frame sets 0, k, 2k, ... only (1: every frame set)
  int max_points = 40;                 // points tracked per pair: a homography fitted to 40 spread points
                                       //   averages their LK noise to ~0.02 px (STITCHING.md, "Speed")
  double min_spacing_px = 24.0;        // minimum distance between tracked points
  int window_px = 21;                  // LK window side
  int pyramid_levels = 0;              // LK pyramid levels above full resolution (the residual after RANSAC is
                                       //   a pixel or two: full resolution alone tracks it)
  int margin_px = 14;                  // points stay this far inside both images
  double max_forward_backward_px = 0.25;  // a point whose backward track misses its start by more is dropped
  double max_shift_px = 4.0;           // residual shift beyond which the start homography was wrong there
  int min_points = 16;                 // fewer consistent points: keep the input homography
  int iterations = 1;                  // warp-track-solve rounds (a second starts from the first's result)
  OptionProblems check() const;
};

struct SubpixelReport {
  bool success = false;
  int candidates = 0;               // points offered
  int tracked = 0;                  // consistent forward-backward
  int used = 0;                     // kept by the final robust solve
  double median_residual_px = 0.0;  // of the used points under the refined homography
  double median_shift_px = 0.0;     // how far the input homography was off at the points, first round
  Eigen::Matrix3d cam_j_from_cam_i = Eigen::Matrix3d::Identity();
  // The used points as measured: in image i and where they were tracked to in image j (pixels).
  std::vector<Eigen::Vector2d> points_i, points_j;
  std::string reason;               // why it failed
};

// `gray_i`, `gray_j`: CV_8UC1 frames. `cam_j_from_cam_i`: the homography to refine.
// `points_i`: where to measure in image i (for example RANSAC's inlier keypoints); when fewer than
// options.min_points are usable, corners of the overlap are detected instead.
SubpixelReport refine_subpixel(const cv::Mat& gray_i, const cv::Mat& gray_j, const Eigen::Matrix3d& cam_j_from_cam_i,
                               const std::vector<Eigen::Vector2d>& points_i, const SubpixelOptions& options);

}  // namespace skystitch
