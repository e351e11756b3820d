// A recorded scene directory (docs/FORMATS.md): scene.json naming each UAV's video, telemetry and
// calibration, relative to the directory.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "skystitch/geo/wgs84.h"
#include "skystitch/util/status.h"

namespace skystitch {

// The video entry of a UAV in a scene simulated without video (`simulate --no-video`).
inline constexpr const char* kNotRendered = "(not rendered)";

struct SceneUav {
  std::string id;           // what every output calls this source ("uav00")
  std::string video;        // relative to the scene directory, or kNotRendered
  std::string telemetry;    // relative to the scene directory
  std::string calibration;  // relative to the scene directory
};

struct SceneInfo {
  Geodetic reference;  // origin of the local ENU frame; alt_m is the ground plane's ellipsoidal height
  double fps = 20.0;
  std::vector<SceneUav> uavs;
  nlohmann::json extra = nlohmann::json::object();  // further top-level keys, kept on read and write

  // Path of a file of the scene given relative to `scene_dir`.
  static std::string resolve(const std::string& scene_dir, const std::string& relative);
};

// Reads DIR/scene.json; errors name the file and the key. The frame rate must be in (0, 1000] Hz
// (tools divide time into frame periods of at least a millisecond).
Result<SceneInfo> read_scene(const std::string& scene_dir);
Status write_scene(const std::string& scene_dir, const SceneInfo& scene);

}  // namespace skystitch
