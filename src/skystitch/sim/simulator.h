// `skystitch simulate`: writes a scene directory (docs/FORMATS.md) with exact ground truth.
#pragma once

#include <atomic>
#include <string>

#include "skystitch/io/video.h"
#include "skystitch/sim/scenario.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct SimulateRunOptions {
  VideoWriterOptions video;      // H.264 settings; fps is taken from the scenario
  int threads = 0;               // UAVs rendered at once; 0: one per hardware thread
  bool write_video = true;       // false: telemetry and truth only (fast, for statistics)
  bool overwrite = false;        // replace an existing scene in the output directory
  bool progress = true;          // progress bar on stderr
  const std::atomic<bool>* cancel = nullptr;  // set (e.g. by SIGINT) to stop early and clean up
  OptionProblems check() const {
    // The video's fps and gop come from the scenario; the rest must hold.
    VideoWriterOptions v = video;
    v.fps = 20, v.gop = 20;
    return OptionProblems().nested("video", v.check()).in_range("threads", threads, 0, 1024);
  }
};

struct SimulateReport {
  int uavs = 0;
  int frames_per_uav = 0;
  double seconds = 0;            // wall-clock time taken
  double min_valid_fraction = 1; // the worst frame's share of pixels that see the texture
  bool cancelled = false;
};

// Simulates `options` into `out_dir`. The directory must be new or empty, or hold an earlier scene
// and `overwrite` be set. scene.json is written last, so an interrupted run leaves no scene that
// readers would take for complete.
Result<SimulateReport> simulate_scene(const SimulatorOptions& options, const std::string& out_dir,
                                      const SimulateRunOptions& run);

}  // namespace skystitch
