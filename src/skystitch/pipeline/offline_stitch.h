// `skystitch stitch`: a recorded scene (docs/FORMATS.md) through the UAV-side and ground-station
// pipelines into OUT_DIR/panorama.mp4 and OUT_DIR/frames.jsonl.
#pragma once

#include <atomic>
#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skystitch/pipeline/ground_station.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct StitchRunOptions {
  UavNodeOptions uav;
  GroundStationOptions station;
  CanvasOptions canvas;
  int threads = 0;               // worker threads, 0: one per core
  int64_t max_frames = 0;        // output frames to write, 0: all
  int crf = 20;                  // panorama video quality (x264 CRF)
  std::string preset = "veryfast";
  bool progress = true;
  double telemetry_hold_s = 1.0; // a NaN telemetry row reuses the last good one up to this old
  double sync_tolerance_ms = 0.0; // a frame belongs to an output instant when its capture time is this close
                                  //   (0: half the frame period); later or earlier ones count as missing there
  const std::atomic<bool>* cancel = nullptr;
  bool check() const;
};

struct StitchSummary {
  int64_t frames = 0;               // written
  int64_t source_frames = 0;        // source frames that were present
  int64_t stitched = 0, predicted = 0, extrapolated = 0, prior = 0, missing = 0;  // source states over all frames
  int64_t pairs = 0, accepted = 0, predicted_pairs = 0;
  double seconds = 0.0;
  bool cancelled = false;
};

// The canvas covering every footprint the telemetry rows give (`stitch` passes a whole recording,
// the live ground station the first frames). Errors: no usable row.
Result<Canvas> telemetry_canvas(const LocalEnu& enu, const std::vector<SourceSetup>& setups,
                                const std::vector<std::vector<TelemetrySample>>& telemetry, const CanvasOptions& options);

// Estimates and composites one frame set. A stage that throws (a broken contract deep in a
// library) costs this frame set its alignment, never the run: it is composited from the priors (and
// the temporal state reset), or the frame is black; each kind is logged once (`logged`).
cv::Mat stitch_frame_set(const GroundStation& station, const FrameSet& set, TemporalState* temporal,
                         std::set<std::string>* logged, FrameAlignment* alignment);

// Per output frame, one JSON object (frames.jsonl, docs/FORMATS.md).
nlohmann::json frame_record(const FrameAlignment& a, const GroundStation& station, const LocalEnu& enu);

Result<StitchSummary> stitch_scene(const std::string& scene_dir, const std::string& out_dir,
                                   const StitchRunOptions& options);

}  // namespace skystitch
