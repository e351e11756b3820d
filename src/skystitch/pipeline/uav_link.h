// The ground station's side of the UAV link: one received frame (its image and the KLV that came
// with it, see pipeline/uav_stream.h) back into the FramePacket the UAV node computed.
#pragma once

#include <span>

#include <opencv2/core.hpp>

#include "skystitch/pipeline/uav_node.h"
#include "skystitch/util/status.h"

namespace skystitch {

// `ground_alt_m`: the ground plane's height, to turn ST 0601's true altitude into height above
// ground when the private packet carries no full-precision telemetry. Errors say what is missing
// or damaged (the frame is then unusable for stitching).
Result<FramePacket> packet_from_link(const cv::Mat& image, std::span<const uint8_t> klv, double ground_alt_m);

}  // namespace skystitch
