// The terrain classes of a map run (issue 15, feature/terrain_class.h): OUT_DIR/frames.jsonl, one
// line per frame the mapper took, and OUT_DIR/terrain.png, the keyframes' footprints coloured by
// class over the map, outlined where no tie placed them (their telemetry did).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "skystitch/feature/terrain_class.h"
#include "skystitch/map/map_export.h"
#include "skystitch/map/mapper.h"
#include "skystitch/station/map_sources.h"
#include "skystitch/util/status.h"

namespace skystitch {

struct MapFrameRecord {
  int source = 0;
  int64_t frame = -1;
  int64_t t_us = 0;
  long keyframe = -1;  // the keyframe this frame became, or its source's last keyframe before it
  bool is_keyframe = false;
  TerrainMeasure terrain;
  double mapper_ms = 0.0;  // the mapper's time on it (terrain measure, keyframe choice, matching, solves)
  double match_ms = 0.0, solve_ms = 0.0;  // of it, a keyframe's matching (its pairs) and its solves
  // Its solves' work (MapperStats::solve_view_iterations) and iterations: their cost, whatever else
  // the machine runs.
  int64_t solve_view_iterations = 0, solve_iterations = 0;
};

// frames.jsonl: per frame its source id, frame, t_us, mapper_ms, terrain class and measures, whether it is a
// keyframe and the placement of the keyframe that stands for it (a frame between keyframes is in
// the map only through the keyframe before it).
Status write_frames_jsonl(const std::string& path, const std::vector<MapFrameRecord>& records,
                          const Mapper& mapper, const MapSources& scene);

// terrain.png: `colour` (the map, CV_8UC3; weight CV_8UC1, 0 where nothing was mapped) greyed, the
// keyframes' footprints filled with their class's colour, outlined red where they fell back to
// telemetry, with a legend; at most max_px on its longer side. georef: the map's top-left corner and
// pixel size in the ENU frame of `mapper`.
Status write_terrain_picture(const std::string& path, const cv::Mat& colour, const cv::Mat& weight,
                             const MapGeoref& georef, const Mapper& mapper, int max_px);

// map.json's "terrain": per class (TerrainClass order) its frames, keyframes and keyframes no tie
// placed; and "reprojection_px".
nlohmann::json terrain_json(const int64_t frames[3], const int64_t keyframes[3], const int64_t not_tied[3]);
nlohmann::json reprojection_json(const Mapper::ReprojectionStats& r);

}  // namespace skystitch
