// The UAV side of SkyStitch: what one drone computes on board for every frame before sending it
// (ORB features, and the inter-frame flow homography). The offline driver runs it in-process, one
// per UAV as in the air; a UAV node (live/uav_stream.h) runs it before sending each frame.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/compose/lens.h"
#include "skystitch/feature/orb.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/station/frame_packet.h"
#include "skystitch/track/frame_flow.h"

namespace skystitch {

struct UavNodeOptions {
  OrbOptions orb;
  bool compute_flow = false;  // also the homography from the previous frame (the temporal stage's input)
  FlowOptions flow;
  // The camera's calibration: a lens with distortion coefficients is corrected (one remap, computed
  // once) before anything else, and the packet carries the pinhole image. Default: no correction.
  CameraIntrinsics lens;
  OptionProblems check() const { return OptionProblems().nested("orb", orb.check()).nested("flow", flow.check()); }
};

// One per UAV: it keeps the previous frame for the inter-frame motion. Not thread-safe; different
// nodes may run in parallel.
class UavNode {
 public:
  explicit UavNode(UavNodeOptions options);
  FramePacket process(int64_t frame, const cv::Mat& bgr, const TelemetrySample& telemetry);

 private:
  UavNodeOptions options_;
  std::shared_ptr<const LensCorrection> lens_;  // shared by copies of the node
  cv::Mat previous_gray_;
  std::vector<cv::Mat> previous_pyramid_;      // its flow pyramid, built once
  int64_t previous_frame_ = -1;
  std::vector<cv::Point2f> previous_corners_;  // the previous frame's strongest features, spread: the flow tracks them
  int fast_threshold_ = 0;                     // tuned per frame (OrbOptions::corners_per_candidate)
};

}  // namespace skystitch
