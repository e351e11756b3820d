// `skystitch ground --map DIR`: the map that accumulates while the station runs. Every frame set's
// packets go to a map session (station/map_session.h) on a thread of its own (the mapper takes tens
// of milliseconds a frame, a loop's solve up to seconds), through a bounded queue: a set that finds
// it full is dropped and counted (the next keyframe is still tied to its predecessor by features).
// Every `preview_every` keyframes the map so far, coarse, goes to DIR/map_live.jpg and to the
// browser view (/map.jpg). On close the queue drains, the final solve runs and the map's files
// (map.tif, heights, footprints, map.json: docs/FORMATS.md) are written to DIR.
#pragma once

#include <memory>
#include <string>

#include "skystitch/net/http_view.h"
#include "skystitch/station/frame_sink.h"
#include "skystitch/station/map_session.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct LiveMapOptions {
  std::string dir;  // empty: no map
  MapSessionOptions map;
  int queue_sets = 16;    // frame sets waiting for the mapper (each holds a copy of its pictures:
                          //   16 sets of six 1280x1024 UAVs are some 380 MB)
  int preview_every = 5;  // keyframes between previews
  int preview_max_px = 1600;
  OptionProblems check() const;
};

// What the map's thread did, for the run's summary.
struct LiveMapReport {
  int64_t sets_queued = 0, sets_dropped = 0;  // frame sets the queue took; refused while full, or thrown on
  int64_t keyframes = 0, previews = 0;
  bool written = false;  // the map's files are in dir
  MapSummary summary;
};

// A frame sink that maps what the station outputs; `view` (optional) gets the previews. Opening
// creates dir. report (optional) is filled on close.
Result<std::unique_ptr<FrameSink>> open_map_sink(MapSources sources, const LiveMapOptions& options,
                                                 HttpView* view, LiveMapReport* report);

}  // namespace skystitch
