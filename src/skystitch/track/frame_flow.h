// Inter-frame motion on the UAV side (SkyStitch §3.4): the homography F between a camera's
// consecutive frames, from corners tracked by pyramidal Lucas-Kanade and a RANSAC fit. Over flat
// ground this is exact; the ground station uses it to predict failed pairs and to smooth alignments.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/util/options.h"

namespace skystitch {

struct FlowOptions {
  int max_points = 300;                  // corners tracked
  double min_spacing_px = 20.0;          // minimum distance between corners
  double corner_quality = 0.01;          // Shi-Tomasi quality, relative to the strongest corner
  int window_px = 21;                    // LK window side (odd)
  int pyramid_levels = 3;                // LK pyramid levels above full resolution
  double max_forward_backward_px = 0.5;  // a track whose backward track misses its start by more is dropped
  double inlier_threshold_px = 1.0;      // RANSAC residual for a track to agree with the homography
  int ransac_iterations = 256;
  int min_inliers = 20;                  // fewer: no flow for this frame
  uint64_t random_seed = 1;
  // When the full-resolution estimate fails (typically a sharp frame next to a blurred one, whose
  // corners no longer look alike), retry on both frames reduced by this factor and equally smoothed,
  // where blur differences shrink. 0: no retry.
  int reduced_retry_factor = 4;
  OptionProblems check() const;
};

// A frame's motion as its UAV sends it with the frame: cam_(frame)_from_cam_(from_frame), pixels to
// pixels. The ground station's temporal stage (temporal_filter.h) reads it.
struct InterFrameMotion {
  bool valid = false;       // the node's estimate succeeded
  int64_t from_frame = -1;  // the frame it moves from; -1: none was sent (the first frame, or no flow)
  Eigen::Matrix3d now_from_prev = Eigen::Matrix3d::Identity();
  int inliers = 0;
};

struct FlowReport {
  bool success = false;
  Eigen::Matrix3d now_from_prev = Eigen::Matrix3d::Identity();  // cam_k_from_cam_(k-1), pixels to pixels
  int corners = 0;   // detected in the previous frame
  int tracked = 0;   // forward-backward consistent
  int inliers = 0;   // agreeing with the homography
  double rms_px = 0.0;
  bool reduced = false;  // found by the reduced-resolution retry (less precise, ~0.1 px x the factor)
  std::string reason;  // why it failed
};

// `prev_gray`, `gray`: consecutive CV_8UC1 frames of one camera, the same size. `corners`: points
// of prev_gray to track (a UAV passes its previous frame's strongest features, which it has anyway);
// empty or too few: Shi-Tomasi corners are detected.
// `prev_pyramid`, `pyramid`: the frames' flow_pyramid()s, when the caller keeps them (each frame's is
// then built once, not twice); null: built here.
FlowReport estimate_frame_flow(const cv::Mat& prev_gray, const cv::Mat& gray, const FlowOptions& options,
                               const std::vector<cv::Point2f>& corners = {},
                               const std::vector<cv::Mat>* prev_pyramid = nullptr,
                               const std::vector<cv::Mat>* pyramid = nullptr);

// The Lucas-Kanade pyramid (with derivatives) of a CV_8UC1 frame, for estimate_frame_flow().
std::vector<cv::Mat> flow_pyramid(const cv::Mat& gray, const FlowOptions& options);

}  // namespace skystitch
