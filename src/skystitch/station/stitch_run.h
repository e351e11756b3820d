// The glue every run of the ground station shares, offline or live: the canvas from telemetry, and
// one frame set estimated and composited without ever ending the run.
#pragma once

#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/geo/wgs84.h"
#include "skystitch/station/ground_station.h"
#include "skystitch/util/status.h"

namespace skystitch {

// The canvas covering every footprint the telemetry rows give (`stitch` passes a whole recording,
// the live ground station the first frames). Errors: no usable row.
Result<Canvas> telemetry_canvas(const LocalEnu& enu, const std::vector<SourceSetup>& setups,
                                const std::vector<std::vector<TelemetrySample>>& telemetry, const CanvasOptions& options);

// Estimates and composites one frame set after another, carrying the temporal state. A stage that
// throws (a broken contract deep in a library, or data no check caught) costs that frame set its
// alignment, never the run: it is composited from the priors (and the temporal state reset), or the
// frame is black; each kind is logged once and counted.
class FrameSetStitcher {
 public:
  explicit FrameSetStitcher(const GroundStation& station);
  cv::Mat stitch(const FrameSet& set, FrameAlignment* alignment);
  // Forgets the temporal state (a recording that starts over).
  void reset() { filter_.reset(); }
  const GroundStation& station() const { return station_; }
  int64_t estimate_failures() const { return estimate_failures_; }
  int64_t compose_failures() const { return compose_failures_; }

 private:
  const GroundStation& station_;
  TemporalFilter filter_;
  int64_t estimate_failures_ = 0, compose_failures_ = 0, unreadable_logged_ = 0;
};

}  // namespace skystitch
