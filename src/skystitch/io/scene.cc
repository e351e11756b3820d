#include "skystitch/io/scene.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

namespace skystitch {

namespace fs = std::filesystem;

std::string SceneInfo::resolve(const std::string& scene_dir, const std::string& relative) {
  const fs::path p(relative);
  return p.is_absolute() ? p.string() : (fs::path(scene_dir) / p).string();
}

namespace {

Status require_number(const nlohmann::json& j, const char* key, const std::string& where, double* out) {
  if (!j.contains(key) || !j[key].is_number()) return Status::error(where + ": missing number '" + key + "'");
  *out = j[key].get<double>();
  if (!std::isfinite(*out)) return Status::error(where + ": '" + key + "' is not finite");
  return Status();
}

Status require_string(const nlohmann::json& j, const char* key, const std::string& where, std::string* out) {
  if (!j.contains(key) || !j[key].is_string() || j[key].get<std::string>().empty()) {
    return Status::error(where + ": missing string '" + key + "'");
  }
  *out = j[key].get<std::string>();
  return Status();
}

}  // namespace

Result<SceneInfo> read_scene(const std::string& scene_dir) {
  const std::string path = (fs::path(scene_dir) / "scene.json").string();
  std::ifstream in(path);
  if (!in) return Status::error(path + ": cannot open (is '" + scene_dir + "' a scene directory?)");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    return Status::error(path + ": not valid JSON: " + e.what());
  }
  if (!j.is_object()) return Status::error(path + ": top level must be an object");
  SceneInfo scene;
  if (!j.contains("reference") || !j["reference"].is_object()) {
    return Status::error(path + ": missing object 'reference'");
  }
  const std::string ref_where = path + ": reference";
  for (auto [key, out] : {std::pair{"lat_deg", &scene.reference.lat_deg}, std::pair{"lon_deg", &scene.reference.lon_deg},
                          std::pair{"alt_m", &scene.reference.alt_m}}) {
    if (Status s = require_number(j["reference"], key, ref_where, out); !s) return s;
  }
  if (std::abs(scene.reference.lat_deg) > 90.0 || std::abs(scene.reference.lon_deg) > 180.0) {
    return Status::error(ref_where + ": latitude/longitude out of range");
  }
  if (Status s = require_number(j, "fps", path, &scene.fps); !s) return s;
  if (!(scene.fps > 0 && scene.fps <= 1000))
    return Status::error(path + ": 'fps' is " + std::to_string(scene.fps) + "; it must be in (0, 1000] frames per second");
  if (!j.contains("uavs") || !j["uavs"].is_array() || j["uavs"].empty()) {
    return Status::error(path + ": 'uavs' must be a non-empty array");
  }
  std::set<std::string> ids;
  for (size_t i = 0; i < j["uavs"].size(); ++i) {
    const nlohmann::json& u = j["uavs"][i];
    const std::string where = path + ": uavs[" + std::to_string(i) + "]";
    if (!u.is_object()) return Status::error(where + " must be an object");
    SceneUav uav;
    for (auto [key, out] : {std::pair{"id", &uav.id}, std::pair{"video", &uav.video},
                            std::pair{"telemetry", &uav.telemetry}, std::pair{"calibration", &uav.calibration}}) {
      if (Status s = require_string(u, key, where, out); !s) return s;
    }
    if (!ids.insert(uav.id).second) return Status::error(where + ": duplicate id '" + uav.id + "'");
    scene.uavs.push_back(uav);
  }
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it.key() != "reference" && it.key() != "fps" && it.key() != "uavs") scene.extra[it.key()] = it.value();
  }
  return scene;
}

Status write_scene(const std::string& scene_dir, const SceneInfo& scene) {
  nlohmann::json j = scene.extra.is_object() ? scene.extra : nlohmann::json::object();
  j["reference"] = {{"lat_deg", scene.reference.lat_deg}, {"lon_deg", scene.reference.lon_deg},
                    {"alt_m", scene.reference.alt_m}};
  // A whole frame rate is written as an integer ("fps": 20), as the format shows it.
  if (scene.fps == std::floor(scene.fps) && scene.fps < 1e6) {
    j["fps"] = static_cast<int64_t>(scene.fps);
  } else {
    j["fps"] = scene.fps;
  }
  j["uavs"] = nlohmann::json::array();
  for (const SceneUav& u : scene.uavs) {
    j["uavs"].push_back({{"id", u.id}, {"video", u.video}, {"telemetry", u.telemetry}, {"calibration", u.calibration}});
  }
  const std::string path = (fs::path(scene_dir) / "scene.json").string();
  std::ofstream out(path);
  if (!out) return Status::error(path + ": cannot write");
  out << j.dump(2) << "\n";
  return out ? Status() : Status::error(path + ": write failed");
}

}  // namespace skystitch
