// One frame set's state through GroundStation::estimate()'s steps (internal to station/).
#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/align/global_alignment.h"
#include "skystitch/align/overlap_graph.h"
#include "skystitch/estimate/ransac.h"
#include "skystitch/feature/feature_set.h"
#include "skystitch/station/ground_station.h"

namespace skystitch {

struct GroundStation::Work {
  Work(const FrameSet& s, TemporalFilter* f) : set(s), filter(f), n(static_cast<int>(s.packets.size())) {}
  const FrameSet& set;
  TemporalFilter* filter;  // null: no temporal stage
  int n;
  FrameAlignment out;
  std::vector<FeatureSet> features;
  std::vector<cv::Mat> gray;  // for the sub-pixel stage
  std::vector<Eigen::Matrix3d> enu_from_cam;
  // Per source: its last alignment advanced by the flow that came with this frame (temporal stage).
  std::vector<std::optional<Eigen::Matrix3d>> prediction;
  // The priors the matcher searches around: telemetry, corrected by the last stitched offset.
  std::vector<Eigen::Matrix3d> search;
  std::vector<char> search_valid;
  std::vector<CandidatePair> candidates;
  struct Matches {
    std::vector<Eigen::Vector2d> src, dst;  // pixels of a, pixels of b
    std::vector<int> src_keypoint;          // index of each src point among a's keypoints
  };
  std::vector<Matches> matches;  // per candidate pair
  std::vector<RansacReport<Eigen::Matrix3d>> ransac;
  // Per candidate pair: the correspondences that measured it (full-image pixels): the sub-pixel
  // stage's re-measured points where it refined the pair, else RANSAC's inliers.
  std::vector<Matches> measured;
  bool refine_now = false;  // the sub-pixel stage runs on this frame set
  std::vector<PairConstraint> constraints;
  bool fused() const { return filter != nullptr && filter->options().fused(); }
};

}  // namespace skystitch
