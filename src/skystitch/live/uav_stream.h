// `skystitch uav`: one UAV node. It plays one UAV of a recorded scene (its video and telemetry, in
// real time or as fast as it can), or any video with its own KLV, an SRT file or a live MAVLink port
// (live/node_frames.h), runs the on-board part of SkyStitch on every frame (ORB features
// and the inter-frame flow, station/uav_node.h), and sends H.264 video plus a KLV data stream in
// MPEG-TS: per frame an ST 0601 packet (time, attitude, position, field of view) and skystitch's
// private packet (features, flow), klv/. The target is a udp:// address or a file.
// The node keeps no queue: each frame is read, processed and sent before the next is read, so a
// slow link slows the node instead of growing its memory; --max-rate drops frames (by capture time)
// to stay under a frame rate, and the drops are counted. In real time without an epoch a node
// that falls behind (a loaded machine) sends its frames late rather than skipping them (counted).
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "skystitch/live/node_frames.h"
#include "skystitch/station/uav_node.h"
#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct UavStreamOptions {
  UavNodeOptions node;
  bool realtime = true;       // pace frames by their capture times; false: as fast as possible
  double max_rate_fps = 0.0;  // send at most this many frames per second of capture time, 0: all
  // Real time: the scene's first frame is due at this wall-clock time (us since 1970; 0: when the
  // node starts). Nodes given one epoch play their UAVs in step; a node started late (restarted)
  // skips the frames whose time has passed instead of falling behind.
  int64_t epoch_us = 0;
  double speed = 1.0;         // real time: playback speed (0.5 plays the scene at half speed)
  bool loop = false;          // play the recording again from the start when it ends (soak runs)
  int features_per_chunk = 12;  // features per KLV chunk (net/uav_link.h)
  int64_t max_frames = 0;     // frames to send, 0: all
  int crf = 23;               // H.264 quality of the link (x264 CRF)
  std::string preset = "veryfast";
  double drop_share = 0.0;     // fault injection: share of transport packets dropped
  double corrupt_share = 0.0;  // ... and damaged (reproducible from fault_seed)
  uint64_t fault_seed = 1;
  bool progress = true;
  const std::atomic<bool>* cancel = nullptr;
  OptionProblems check() const;
};

struct UavStreamSummary {
  int64_t sent = 0;               // frames sent
  int64_t dropped_rate = 0;       // dropped by --max-rate
  int64_t without_telemetry = 0;  // frames with no (finite) telemetry row: not sent
  int64_t damaged = 0;            // frames the decoder had to conceal errors in: not sent
  int64_t skipped_late = 0;       // real time with an epoch in the past: frames whose time had passed
  int64_t sent_late = 0;          // real time without an epoch: frames sent over a period after their time
  double median_onboard_ms = 0.0; // capture (due time, or read) to sent: features, flow, encoding
  int64_t transport_packets = 0, transport_dropped = 0, transport_corrupted = 0;  // fault injection
  double seconds = 0.0;
  bool cancelled = false;
};

// One UAV of a recorded scene. Errors name the scene file and list its UAVs.
Result<UavSource> scene_uav_source(const std::string& scene_dir, const std::string& uav_id);

Result<UavStreamSummary> stream_uav(const UavSource& source, const std::string& target, const UavStreamOptions& options);
Result<UavStreamSummary> stream_uav(const std::string& scene_dir, const std::string& uav_id, const std::string& target,
                                    const UavStreamOptions& options);

}  // namespace skystitch
