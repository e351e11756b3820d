// Helpers shared by the pipeline's scene tests (not installed): simulate a scene, stitch it quietly,
// read its frames.jsonl.
#pragma once

#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "skystitch/pipeline/offline_stitch.h"
#include "skystitch/sim/simulator.h"
#include "skystitch/sim/testing.h"

namespace skystitch::testing {

// A rows x cols hover grid of 1280 x 1024 cameras over the bundled texture, with the issue's
// disturbances: 2 degrees of tilt noise, 1.5 m GPS error (also the defaults).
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

inline void simulate(const SimulatorOptions& o, const std::string& dir) {
  SimulateRunOptions run;
  run.progress = false;
  auto r = simulate_scene(o, dir, run);
  ASSERT_TRUE(r.ok()) << r.status().message();
}

inline StitchRunOptions quiet_run() {
  StitchRunOptions o;
  o.progress = false;
  return o;
}

inline std::vector<nlohmann::json> read_jsonl(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line)) out.push_back(nlohmann::json::parse(line));
  return out;
}

}  // namespace skystitch::testing
