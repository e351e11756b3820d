// Helpers shared by the offline driver's tests (not installed).
#pragma once

#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "skystitch/eval/stitch_eval.h"
#include "skystitch/offline/stitch_driver.h"
#include "skystitch/sim/testing.h"
#include "skystitch/station/testing.h"

namespace skystitch::testing {

inline StitchRunOptions quiet_run() {
  StitchRunOptions o;
  o.progress = false;
  return o;
}

// A stitch of a simulated scene, evaluated against its truth, with its frames.jsonl records; a
// failing stage fails the test.
struct StitchRun {
  EvalReport eval;
  std::vector<nlohmann::json> frames;
};

// The evaluation reads frames.jsonl only: no panorama.mp4 is encoded.
inline StitchRun stitch_and_eval(const std::string& scene, const std::string& out, StitchRunOptions o) {
  StitchRun run;
  o.video = false;
  auto summary = stitch_scene(scene, out, o);
  EXPECT_TRUE(summary.ok()) << summary.status().message();
  if (!summary.ok()) return run;
  auto report = evaluate_stitch(scene, out, EvalOptions{});
  EXPECT_TRUE(report.ok()) << report.status().message();
  if (report.ok()) run.eval = *report;
  run.frames = read_jsonl(out + "/frames.jsonl");
  return run;
}

}  // namespace skystitch::testing
