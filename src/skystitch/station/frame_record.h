// frames.jsonl's record of one frame set (docs/FORMATS.md): the canvas's georeference, every
// source's placement and state, every candidate pair's result, the temporal mode and the timings.
#pragma once

#include <array>

#include <nlohmann/json.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/geo/wgs84.h"
#include "skystitch/station/ground_station.h"

namespace skystitch {

// The canvas's corners on the ground, WGS84: top-left, top-right, bottom-right, bottom-left at the
// outer pixel edges (the order of ST 0601's corner tags 82-89).
std::array<Geodetic, 4> canvas_corners(const Canvas& canvas, const LocalEnu& enu);

nlohmann::json frame_record(const FrameAlignment& alignment, const GroundStation& station);

}  // namespace skystitch
