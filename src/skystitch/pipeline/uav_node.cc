#include "skystitch/pipeline/uav_node.h"

#include <stdexcept>

#include <opencv2/imgproc.hpp>

namespace skystitch {

UavNode::UavNode(UavNodeOptions options) : options_(std::move(options)) {
  if (!options_.check()) throw std::invalid_argument("UavNode: invalid options");
}

FramePacket UavNode::process(int64_t frame, const cv::Mat& bgr, const TelemetrySample& telemetry) {
  FramePacket p;
  p.frame = frame;
  p.t_us = telemetry.t_us;
  p.telemetry = telemetry;
  p.image = bgr;
  cv::Mat gray;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  p.features = serialize_features(extract_orb(gray, options_.orb));
  if (options_.compute_flow) {
    if (!previous_gray_.empty() && previous_gray_.size() == gray.size()) {
      const FlowReport f = estimate_frame_flow(previous_gray_, gray, options_.flow);
      p.flow_valid = f.success;
      p.flow_from_frame = previous_frame_;
      p.flow_now_from_prev = f.now_from_prev;
      p.flow_inliers = f.inliers;
    }
    previous_gray_ = gray;
    previous_frame_ = frame;
  }
  return p;
}

}  // namespace skystitch
