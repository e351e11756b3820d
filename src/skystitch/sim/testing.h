// Scenario options shared by the simulator's tests (not installed).
#pragma once

#include "skystitch/sim/scenario.h"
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

}  // namespace skystitch::testing
