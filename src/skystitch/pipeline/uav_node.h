// The UAV side of SkyStitch: what one drone computes on board for every frame before sending it.
// `skystitch stitch` runs it in-process; the network node of a later issue runs the same class.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include <Eigen/Core>

#include "skystitch/feature/orb.h"
#include "skystitch/sensor/telemetry.h"
#include "skystitch/track/frame_flow.h"

namespace skystitch {

struct UavNodeOptions {
  OrbOptions orb;
  bool compute_flow = false;  // also the homography from the previous frame (the temporal stage's input)
  FlowOptions flow;
  bool check() const { return orb.check() && flow.check(); }
};

// One frame as it leaves a UAV: the image, its telemetry and its features in their wire form.
struct FramePacket {
  int64_t frame = -1;                  // the source's video frame index
  int64_t t_us = 0;                    // capture time (from the telemetry)
  TelemetrySample telemetry;
  bool telemetry_held = false;         // the sample is an earlier one held over a gap (NaN row)
  std::vector<uint8_t> features;       // serialize_features()
  cv::Mat image;                       // BGR frame
  // Inter-frame motion, when the node computes it: cam_(frame)_from_cam_(flow_from_frame).
  bool flow_valid = false;
  int64_t flow_from_frame = -1;
  Eigen::Matrix3d flow_now_from_prev = Eigen::Matrix3d::Identity();
  int flow_inliers = 0;
};

// One per UAV: it keeps the previous frame for the inter-frame motion. Not thread-safe; different
// nodes may run in parallel.
class UavNode {
 public:
  explicit UavNode(UavNodeOptions options);
  FramePacket process(int64_t frame, const cv::Mat& bgr, const TelemetrySample& telemetry);

 private:
  UavNodeOptions options_;
  cv::Mat previous_gray_;
  std::vector<cv::Mat> previous_pyramid_;      // its flow pyramid, built once
  int64_t previous_frame_ = -1;
  std::vector<cv::Point2f> previous_corners_;  // the previous frame's strongest features, spread: the flow tracks them
  int fast_threshold_ = 0;                     // tuned per frame (OrbOptions::corners_per_candidate)
};

}  // namespace skystitch
