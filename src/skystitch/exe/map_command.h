// `skystitch map`: the command-line front end of offline/map_driver.h (and `eval` of a map,
// eval/map_eval.h).
#pragma once

#include <string>

#include <CLI/CLI.hpp>

#include "skystitch/offline/map_driver.h"

namespace skystitch {

struct MapCommandArgs {
  std::string scene_dir;
  std::string out_dir;
  bool quiet = false;
  bool eval = false;
  std::string max_memory = "512M";
  MapRunOptions options;
};
CLI::App* add_map_command(CLI::App& app, MapCommandArgs& args);
int run_map_command(MapCommandArgs& args);

}  // namespace skystitch
