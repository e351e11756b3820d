// `skystitch stitch` and `skystitch eval`: command-line front ends of pipeline/offline_stitch.h and
// eval/stitch_eval.h.
#pragma once

#include <string>

#include <CLI/CLI.hpp>

#include "skystitch/eval/stitch_eval.h"
#include "skystitch/pipeline/offline_stitch.h"

namespace skystitch {

struct StitchCommandArgs {
  std::string scene_dir;
  std::string out_dir;
  std::string matcher = "search";
  std::string score = "spread";
  std::string align = "joint-ls";
  std::string blend = "multiband";
  std::string temporal = "fused";
  std::string fusion = "joint";
  std::string late = "extrapolate";
  bool no_recovery = false;
  bool no_drift_compensation = false;
  bool no_subpixel = false;
  bool no_gain = false;
  bool quiet = false;
  bool eval = false;
  StitchRunOptions options;
};
CLI::App* add_stitch_command(CLI::App& app, StitchCommandArgs& args);
int run_stitch_command(StitchCommandArgs& args);

struct EvalCommandArgs {
  std::string scene_dir;
  std::string out_dir;
  std::string json_path;  // default OUT_DIR/eval.json
  EvalOptions options;
};
CLI::App* add_eval_command(CLI::App& app, EvalCommandArgs& args);
int run_eval_command(EvalCommandArgs& args);

}  // namespace skystitch
