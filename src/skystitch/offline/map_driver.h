// `skystitch map`: a recorded scene (docs/FORMATS.md) through the UAV side (features, flow) and a map
// session (station/map_session.h) into one accumulating map in OUT_DIR, with a progress bar and a
// summary.
#pragma once

#include <atomic>
#include <string>

#include "skystitch/offline/scene_frames.h"
#include "skystitch/station/map_session.h"
#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct MapRunOptions : MapSessionOptions {
  SceneFramesOptions frames;  // the UAV side, telemetry hold, synchronisation, how many instants
  bool progress = true;
  const std::atomic<bool>* cancel = nullptr;
  OptionProblems check() const;
};

Result<MapSummary> map_scene(const std::string& scene_dir, const std::string& out_dir,
                             const MapRunOptions& options);

}  // namespace skystitch
