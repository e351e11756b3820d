// Scenario options and scenes shared by the tests (not installed).
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

#include <gtest/gtest.h>

#include "skystitch/sim/scenario.h"
#include "skystitch/sim/simulator.h"
#include "skystitch/util/testing.h"

namespace skystitch::testing {

inline std::string bundled_texture_path() { return source_data_dir() + "/brighton_DJI_0018.jpg"; }

// One UAV of width x height pixels over the bundled texture; `calm`: no motion disturbance, no camera
// gains and no noise, so that pixels and poses are exactly predictable.
inline SimulatorOptions one_uav_options(int width, int height, bool calm) {
  SimulatorOptions o;
  o.ground.texture_path = bundled_texture_path();
  o.formation.rows = o.formation.cols = 1;
  o.camera.width = width;
  o.camera.height = height;
  if (calm) {
    o.motion = MotionOptions{0.0, 1.0, 0.0, 0.0, 0.0, 0.0};
    o.photometric = PhotometricOptions{0.0, 0.0, 0.0};
  }
  return o;
}

// A rows x cols hover grid of 1280 x 1024 cameras over the bundled texture, with the disturbances of
// the stitching issue: 2 degrees of tilt noise, 1.5 m GPS error (also the defaults).
inline SimulatorOptions grid_scene(int rows, int cols, double overlap, double seconds) {
  SimulatorOptions o = one_uav_options(1280, 1024, false);
  o.formation.rows = rows;
  o.formation.cols = cols;
  o.formation.overlap = overlap;
  o.seconds = seconds;
  o.motion.wind_deg = 2.0;
  o.errors.gps_error_m = 1.5;
  return o;
}

// Simulates a scene into `dir` quietly; fails the test on an error.
inline void simulate(const SimulatorOptions& o, const std::string& dir) {
  SimulateRunOptions run;
  run.progress = false;
  auto r = simulate_scene(o, dir, run);
  ASSERT_TRUE(r.ok()) << r.status().message();
}

// A scene simulated once and shared by the test processes that ask for it under the same name
// (ctest runs every test in a process of its own, so a suite's SetUpTestSuite runs once per test):
// kept under the build directory, keyed by `name` and the test binary's modification time, so that
// a rebuilt binary (a changed simulator) simulates afresh. Its users only read it; a test that
// changes a scene copies it first. Empty (and the test failed) when the simulation fails.
inline std::string shared_scene(const std::string& name, const SimulatorOptions& o) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const auto stamp = fs::last_write_time("/proc/self/exe", ec).time_since_epoch().count();
  const fs::path root = fs::path(SKYSTITCH_BINARY_DIR) / "test_scenes";
  const std::string prefix = name + "_";
  const fs::path scene = root / (prefix + std::to_string(stamp));
  if (fs::exists(scene / "scene.json", ec)) return scene.string();
  fs::create_directories(root, ec);
  for (const auto& e : fs::directory_iterator(root, ec)) {  // scenes of earlier builds
    const std::string entry = e.path().filename().string();
    if (entry.rfind(prefix, 0) == 0 && entry.find(".tmp.") == std::string::npos) fs::remove_all(e.path(), ec);
  }
  const fs::path tmp = root / (name + ".tmp." + std::to_string(::getpid()));
  fs::remove_all(tmp, ec);
  simulate(o, tmp.string());
  if (::testing::Test::HasFatalFailure()) return {};
  fs::rename(tmp, scene, ec);
  if (ec) fs::remove_all(tmp, ec);  // another test process got there first: its scene is the same
  return scene.string();
}

}  // namespace skystitch::testing
