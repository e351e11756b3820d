// The UAV side of SkyStitch: what one drone computes on board for every frame before sending it.
// `skystitch stitch` runs it in-process; the network node of a later issue runs the same class.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/feature/orb.h"
#include "skystitch/sensor/telemetry.h"

namespace skystitch {

struct UavNodeOptions {
  OrbOptions orb;
  bool check() const { return orb.check(); }
};

// One frame as it leaves a UAV: the image, its telemetry and its features in their wire form.
struct FramePacket {
  int64_t frame = -1;                  // the source's video frame index
  int64_t t_us = 0;                    // capture time (from the telemetry)
  TelemetrySample telemetry;
  bool telemetry_held = false;         // the sample is an earlier one held over a gap (NaN row)
  std::vector<uint8_t> features;       // serialize_features()
  cv::Mat image;                       // BGR frame
};

class UavNode {
 public:
  explicit UavNode(UavNodeOptions options);
  FramePacket process(int64_t frame, const cv::Mat& bgr, const TelemetrySample& telemetry) const;

 private:
  UavNodeOptions options_;
};

}  // namespace skystitch
