// `skystitch uav`: command-line front end of live/uav_stream.h.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

#include "skystitch/live/uav_stream.h"

namespace skystitch {

struct UavCommandArgs {
  std::string scene_dir;
  std::string uav_id;
  std::string target;
  std::string video, telemetry, calibration, srt, mavlink;
  double hfov_deg = 0.0;
  double time_offset_s = 0.0;
  double ground_alt_m = 0.0;
  double fps = 20.0;
  bool fast = false;
  bool quiet = false;
  UavStreamOptions options;
};
CLI::App* add_uav_command(CLI::App& app, UavCommandArgs& args);
int run_uav_command(UavCommandArgs& args);

}  // namespace skystitch
