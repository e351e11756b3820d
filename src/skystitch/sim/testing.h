// Scenario options and scenes shared by the tests (not installed).
#pragma once

#include <string>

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

}  // namespace skystitch::testing
