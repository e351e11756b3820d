// What a map is made of, apart from its frames: the reference of its ENU plane and, by source
// index, each source's id and camera; from a recorded scene (`skystitch map`) or a ground station's
// streams (`skystitch ground --map`).
#pragma once

#include <vector>

#include "skystitch/geo/wgs84.h"
#include "skystitch/io/recorded_scene.h"
#include "skystitch/station/ground_station.h"

namespace skystitch {

struct MapSources {
  Geodetic reference;
  std::vector<SourceSetup> sources;
};

inline MapSources map_sources_of(const RecordedScene& scene) {
  MapSources m{scene.info().reference, {}};
  for (const RecordedUav& u : scene.uavs()) m.sources.push_back({u.id, u.calibration});
  return m;
}

}  // namespace skystitch
