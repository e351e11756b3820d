// `skystitch stitch`: a recorded scene (docs/FORMATS.md) through the UAV side and the ground
// station into OUT_DIR/panorama.mp4 (unless video is off) and OUT_DIR/frames.jsonl, with a progress bar and a
// summary.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "skystitch/compose/canvas.h"
#include "skystitch/offline/scene_frames.h"
#include "skystitch/station/ground_station.h"
#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct StitchRunOptions {
  SceneFramesOptions frames;      // the UAV side, telemetry hold, synchronisation, how many instants
  GroundStationOptions station;
  CanvasOptions canvas;
  int threads = 0;                // worker threads, 0: one per core
  int crf = 20;                   // panorama video quality (x264 CRF)
  std::string preset = "veryfast";
  bool video = true;  // write panorama.mp4 (false: frames.jsonl only, for evaluations)
  bool progress = true;
  const std::atomic<bool>* cancel = nullptr;
  OptionProblems check() const;
};

struct StitchSummary {
  int64_t frames = 0;               // written
  int64_t source_frames = 0;        // source frames that were present
  int64_t stitched = 0, predicted = 0, extrapolated = 0, prior = 0, missing = 0;  // source states over all frames
  int64_t pairs = 0, accepted = 0, predicted_pairs = 0;
  double seconds = 0.0;
  bool cancelled = false;
};

Result<StitchSummary> stitch_scene(const std::string& scene_dir, const std::string& out_dir,
                                   const StitchRunOptions& options);

}  // namespace skystitch
