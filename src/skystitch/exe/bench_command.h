// `skystitch bench SCENE_DIR [--vs-opencv]`: the speed harness (STITCHING.md, "Speed"). On the same
// decoded frames, in one process: the UAV side per frame (features + flow, one core), the ground
// station per frame set for growing numbers of sources (features and flow supplied as the UAVs send
// them), and optionally OpenCV's cv::Stitcher on the same frames (full stitch, and compose-only
// after one estimateTransform).
#pragma once

#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "skystitch/exe/stitch_command.h"

namespace skystitch {

struct BenchCommandArgs {
  std::string scene_dir;
  std::string sizes = "2,4,6,8,10,12";  // source counts to measure
  int frames = 20;                      // frame sets decoded and stitched per run
  int reps = 3;                         // runs of the ground station over those frame sets, per size
  bool vs_opencv = false;
  int opencv_reps = 3;                  // cv::Stitcher calls per mode and size
  double soak_s = 0.0;                  // > 0: afterwards loop the largest size this long, watching memory
  std::string json_path;                // default: none
  int threads = 0;                      // ground-station workers, 0: one per core
  StitchRunOptions options;             // station, canvas and UAV options as `stitch` has them
};
CLI::App* add_bench_command(CLI::App& app, BenchCommandArgs& args);
int run_bench_command(BenchCommandArgs& args);

}  // namespace skystitch
