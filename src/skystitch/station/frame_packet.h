// The central types of the ground station: one frame as it leaves a UAV (FramePacket) and the
// frames of one capture instant (FrameSet). Both drivers build them: the offline one from recorded
// files with the UAV side run in-process, the live one from the UAV link.
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/sensor/telemetry.h"
#include "skystitch/track/frame_flow.h"

namespace skystitch {

// One frame as it leaves a UAV: the image, its telemetry and its features in their wire form.
struct FramePacket {
  int64_t frame = -1;             // the source's video frame index
  int64_t t_us = 0;               // capture time (from the telemetry), us since the UNIX epoch
  TelemetrySample telemetry;
  bool telemetry_held = false;    // the sample is an earlier one held over a gap (NaN row)
  std::vector<uint8_t> features;  // serialize_features()
  cv::Mat image;                  // BGR frame
  InterFrameMotion flow;          // from the previous frame, when the node computes it
  bool features_at_ground = false; // a third-party sender's frame: features and flow computed on arrival
};

// One frame set: per source, the packet it sent for this capture time, or nothing.
struct FrameSet {
  int64_t t_us = 0;
  int64_t index = 0;                        // running number of the frame set (sub-pixel every k-th)
  std::vector<const FramePacket*> packets;  // per source; nullptr: missing
  // Per source, its last packet before this set (or nullptr): what an extrapolated source shows.
  std::vector<const FramePacket*> held;
};

// The frame set of `current` packets (per source, nullptr: none this instant); a source without one
// holds its `last` packet (or nullptr), which an extrapolated source shows.
FrameSet make_frame_set(int64_t t_us, int64_t index, std::vector<const FramePacket*> current,
                        const std::vector<const FramePacket*>& last);

}  // namespace skystitch
