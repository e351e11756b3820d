#include "skystitch/pipeline/uav_node.h"

#include <stdexcept>

namespace skystitch {

UavNode::UavNode(UavNodeOptions options) : options_(std::move(options)) {
  if (!options_.check()) throw std::invalid_argument("UavNode: invalid options");
}

FramePacket UavNode::process(int64_t frame, const cv::Mat& bgr, const TelemetrySample& telemetry) const {
  FramePacket p;
  p.frame = frame;
  p.t_us = telemetry.t_us;
  p.telemetry = telemetry;
  p.image = bgr;
  p.features = serialize_features(extract_orb(bgr, options_.orb));
  return p;
}

}  // namespace skystitch
