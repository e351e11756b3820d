// The temporal stage on simulated scenes (issue 4's checks): fusion against per-frame stitching,
// flow alone, the MEKF, drift compensation, missing frames, recovery through failure bursts and
// textureless frames. The filter's own steps are tested in track/temporal_filter_test.cc.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include "skystitch/eval/stitch_eval.h"
#include "skystitch/offline/testing.h"
#include "skystitch/util/statistics.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;
using testing::grid_scene;
using testing::quiet_run;
using testing::read_jsonl;
using testing::simulate;
using testing::stitch_and_eval;
using testing::StitchRun;

// ---- The checks on simulated scenes ----


StitchRunOptions mode(TemporalMode m, bool subpixel) {
  StitchRunOptions o = quiet_run();
  o.station.temporal.mode = m;
  o.station.subpixel.enabled = subpixel;
  return o;
}

void print(const char* what, const EvalReport& r) {
  std::printf("[ %s ] composited median %.3f p95 %.3f | jitter %.3f px | delivery %.1f %% (dropped %.1f %%) | stitched %d "
              "predicted %d prior %d\n",
              what, r.composited.median, r.composited.p95, r.jitter_px, 100 * r.delivery_rate, 100 * r.dropped_rate,
              r.sources_stitched, r.sources_predicted, r.sources_prior);
}

// The 2x3 scene with 3 degrees of wind turbulence, 1.5 s.
class WindScene : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<testing::TempDir>("temporal_wind");
    SimulatorOptions o = grid_scene(2, 3, 0.8, 1.5);
    o.motion.wind_deg = 3.0;
    scene_ = testing::shared_scene("wind_2x3", o);
  }
  static void TearDownTestSuite() { dir_.reset(); }
  static std::string scene() { return scene_; }
  static std::string out(const std::string& name) { return (dir_->path() / name).string(); }
  static std::unique_ptr<testing::TempDir> dir_;
  static std::string scene_;
};
std::unique_ptr<testing::TempDir> WindScene::dir_;
std::string WindScene::scene_;

// The paper's per-frame stitching (ORB + RANSAC, no sub-pixel stage) against the same with fusion:
// the bounds, one third of the jitter at no more than 10 % more median error.
TEST_F(WindScene, FusionCutsJitterToAThirdOfPerFrameStitching) {
  const StitchRun stitch = stitch_and_eval(scene(), out("stitch"), mode(TemporalMode::kStitching, false));
  const StitchRun fused = stitch_and_eval(scene(), out("fused"), mode(TemporalMode::kFused, false));
  print("per-frame stitching, no sub-pixel", stitch.eval);
  print("fused, no sub-pixel", fused.eval);
  ASSERT_GT(stitch.eval.jitter_samples, 100);
  ASSERT_EQ(fused.eval.jitter_samples, stitch.eval.jitter_samples);
  EXPECT_LE(fused.eval.jitter_px, stitch.eval.jitter_px / 3);
  EXPECT_LE(fused.eval.composited.median, 1.1 * stitch.eval.composited.median);
  EXPECT_EQ(fused.eval.delivery_rate, 1.0);
}

// With the sub-pixel stage every frame set is already precise to hundredths of a pixel; fusion
// must still lower the jitter and must not cost accuracy. Flow only is smooth but drifts.
TEST_F(WindScene, FusionHelpsEvenSubpixelStitchingAndFlowAloneDrifts) {
  const StitchRun stitch = stitch_and_eval(scene(), out("stitch_sub"), mode(TemporalMode::kStitching, true));
  const StitchRun fused = stitch_and_eval(scene(), out("fused_sub"), mode(TemporalMode::kFused, true));
  const StitchRun flow = stitch_and_eval(scene(), out("flow_sub"), mode(TemporalMode::kFlow, true));
  print("per-frame stitching", stitch.eval);
  print("fused", fused.eval);
  print("flow only", flow.eval);
  EXPECT_LT(fused.eval.jitter_px, 0.75 * stitch.eval.jitter_px);
  EXPECT_LE(fused.eval.composited.median, 1.1 * stitch.eval.composited.median);
  // Flow only: every source after the first frame set follows its flow ("predicted").
  EXPECT_EQ(flow.eval.sources_stitched, 6);
  EXPECT_EQ(flow.eval.sources_predicted, 6 * 29);
  EXPECT_GT(flow.eval.composited.median, fused.eval.composited.median);
  for (const nlohmann::json& j : fused.frames) EXPECT_EQ(j["temporal"]["mode"], "fused");
  for (const nlohmann::json& j : flow.frames) EXPECT_EQ(j["temporal"]["mode"], "flow");
}

// The paper's fusion (MEKF on rotation, least-squares translation) as the option: it must stay
// accurate and smooth (a translation step pulled only by the GPS once gave 7 px of jitter here).
TEST_F(WindScene, MekfFusionStaysAccurateAndSmooth) {
  StitchRunOptions o = mode(TemporalMode::kFused, true);
  o.station.temporal.fusion = FusionMethod::kMekf;
  const StitchRun mekf = stitch_and_eval(scene(), out("mekf"), o);
  print("fused, mekf", mekf.eval);
  // Recomposing a rigid camera instead of correcting the stitched placement gave 0.087 / 0.44 px.
  EXPECT_LT(mekf.eval.composited.median, 0.08);
  EXPECT_LT(mekf.eval.composited.max, 0.35);
  EXPECT_LT(mekf.eval.jitter_px, 0.25);
  EXPECT_EQ(mekf.eval.delivery_rate, 1.0);
  for (const nlohmann::json& j : mekf.frames) EXPECT_EQ(j["temporal"]["fusion"], "mekf");
}

// Drift compensation: the median search radius falls from 200 px to under 30 px within 50 frames,
// and the matcher compares correspondingly fewer descriptors than without it.
TEST_F(WindScene, DriftCompensationShrinksTheSearchRadius) {
  StitchRunOptions with = mode(TemporalMode::kFused, false), without = with;
  without.station.temporal.drift_compensation = false;
  const StitchRun a = stitch_and_eval(scene(), out("drift_on"), with);
  const StitchRun b = stitch_and_eval(scene(), out("drift_off"), without);
  ASSERT_EQ(a.frames.size(), 30u);
  auto median_radius = [](const nlohmann::json& j) {
    std::vector<double> r;
    for (const auto& p : j["pairs"]) r.push_back(p["search_radius_px"].get<double>());
    return median(r);
  };
  auto comparisons = [](const StitchRun& run) {
    int64_t n = 0;
    for (const auto& j : run.frames)
      for (const auto& p : j["pairs"]) n += p["comparisons"].get<int64_t>();
    return n;
  };
  EXPECT_DOUBLE_EQ(median_radius(a.frames.front()), 200.0);
  int first_small = -1;
  for (size_t k = 0; k < a.frames.size(); ++k) {
    if (median_radius(a.frames[k]) < 30.0) {
      first_small = static_cast<int>(k);
      break;
    }
  }
  ASSERT_GE(first_small, 1);
  EXPECT_LT(first_small, 50);
  int small_after = 0;
  for (size_t k = first_small; k < a.frames.size(); ++k) small_after += median_radius(a.frames[k]) < 30.0;
  EXPECT_GE(small_after, 0.9 * (a.frames.size() - first_small));
  for (const auto& j : b.frames) EXPECT_DOUBLE_EQ(median_radius(j), 200.0);
  const double ratio = static_cast<double>(comparisons(a)) / static_cast<double>(std::max<int64_t>(1, comparisons(b)));
  std::printf("[ drift ] median radius < 30 px from frame %d; descriptor comparisons with/without: %.3f\n", first_small,
              ratio);
  EXPECT_LT(ratio, 0.25);
  // Accuracy does not suffer from the smaller search.
  EXPECT_LE(a.eval.composited.median, 1.1 * b.eval.composited.median);
}

// White (per-frame) telemetry noise, as a barometer's and a cheap GPS's: the telemetry prior jumps
// by pixels every frame, so the search radius shrinks only because each source searches where its
// flow moved its last alignment. Same bounds as on smooth errors; the accuracy holds.
TEST(TemporalScenes, WhiteTelemetryNoiseStillShrinksTheSearchRadius) {
  testing::TempDir dir("temporal_white");
  SimulatorOptions o = grid_scene(2, 3, 0.8, 1.5);
  o.errors.altitude_white_m = 0.3;
  o.errors.attitude_white_deg = 0.5;
  o.errors.gps_white_m = 1.5;
  const std::string scene = (dir.path() / "scene").string();
  simulate(o, scene);
  StitchRunOptions with = mode(TemporalMode::kFused, false);
  const StitchRun a = stitch_and_eval(scene, (dir.path() / "on").string(), with);
  ASSERT_EQ(a.frames.size(), 30u);
  std::vector<double> radii;
  for (size_t k = 5; k < a.frames.size(); ++k)
    for (const auto& p : a.frames[k]["pairs"]) radii.push_back(p["search_radius_px"].get<double>());
  const double late_median = median(radii);
  print("white noise", a.eval);
  std::printf("[ white ] median search radius after frame 5: %.1f px\n", late_median);
  EXPECT_LT(late_median, 30.0);
  EXPECT_LT(a.eval.composited.median, 0.2);  // measured 0.070 px, as on smooth errors
  EXPECT_GE(a.eval.sources_stitched, static_cast<int>(0.9 * 30 * 6));
}

// A source whose frames 10-12 never arrive: its last frame is shown (extrapolated), or it is left
// out, as --late says.
TEST_F(WindScene, MissingFramesAreExtrapolatedOrDropped) {
  const std::string copy = out("gappy");
  fs::copy(scene(), copy, fs::copy_options::recursive);
  {
    // Drop the telemetry rows of uav01's frames 10..12: those frames have no capture time.
    std::ifstream in(copy + "/uav01.csv");
    std::stringstream kept;
    std::string line;
    while (std::getline(in, line)) {
      const std::string frame = line.substr(0, line.find(','));
      if (frame != "10" && frame != "11" && frame != "12") kept << line << '\n';
    }
    in.close();
    std::ofstream(copy + "/uav01.csv", std::ios::trunc) << kept.str();
  }
  StitchRunOptions o = mode(TemporalMode::kFused, false);
  o.frames.max_frames = 16;
  const StitchRun extrapolated = stitch_and_eval(copy, out("gappy_extrapolated"), o);
  o.station.temporal.late = LatePolicy::kDrop;
  const StitchRun dropped = stitch_and_eval(copy, out("gappy_dropped"), o);
  ASSERT_EQ(extrapolated.frames.size(), 16u);
  ASSERT_EQ(dropped.frames.size(), 16u);
  for (int k = 0; k < 16; ++k) {
    const auto& e = extrapolated.frames[k]["sources"][1];
    const auto& d = dropped.frames[k]["sources"][1];
    if (k >= 10 && k <= 12) {
      EXPECT_EQ(e["status"], "extrapolated") << k;
      EXPECT_EQ(e["frame"], 9) << k;
      EXPECT_TRUE(e.contains("extrapolated_pano_from_cam"));
      EXPECT_EQ(d["status"], "missing") << k;
    } else {
      EXPECT_NE(e["status"], "extrapolated") << k;
      EXPECT_NE(d["status"], "missing") << k;
    }
  }
  EXPECT_EQ(extrapolated.eval.sources_extrapolated, 3);
  // The shown last frame stays registered: every composited pair, the stale one included, is good.
  EXPECT_LT(extrapolated.eval.composited.max, 2.0);
}

// Provoked failures: bursts of blurred frames. Recovery (eq. 10) keeps every source delivered.
TEST(TemporalScenes, RecoveryDeliversFramesThroughBlurBursts) {
  testing::TempDir dir("temporal_blur");
  SimulatorOptions o = grid_scene(2, 3, 0.8, 2.0);
  o.failures.bursts = 2;
  o.failures.burst_frames = 5;
  o.failures.kind = FailureKind::kBlur;
  const std::string scene = (dir.path() / "scene").string();
  simulate(o, scene);
  const StitchRun stitch = stitch_and_eval(scene, (dir.path() / "stitch").string(), mode(TemporalMode::kStitching, true));
  const StitchRun fused = stitch_and_eval(scene, (dir.path() / "fused").string(), mode(TemporalMode::kFused, true));
  print("blur bursts, per-frame stitching", stitch.eval);
  print("blur bursts, fused with recovery", fused.eval);
  EXPECT_LT(stitch.eval.delivery_rate, 0.95);  // the bursts do break per-frame stitching
  EXPECT_GE(fused.eval.delivery_rate, 0.99);
  EXPECT_GT(fused.eval.sources_predicted, 0);
  int predicted_pairs = 0;
  for (const auto& j : fused.frames)
    for (const auto& p : j["pairs"]) predicted_pairs += p["predicted"].get<bool>();
  EXPECT_GT(predicted_pairs, 0);
}

// Flat grey bursts leave nothing to track: no flow, no prediction. The source is placed by its
// drift-compensated prior instead of the raw GPS prior: a pixel or so off instead of a hundred.
TEST(TemporalScenes, FlatFramesFallBackToTheDriftCompensatedPrior) {
  testing::TempDir dir("temporal_flat");
  SimulatorOptions o = testing::one_uav_options(640, 512, false);
  o.formation.rows = 1;
  o.formation.cols = 2;
  o.formation.overlap = 0.7;
  o.seconds = 1.5;
  o.failures.bursts = 1;
  o.failures.burst_frames = 5;
  o.failures.kind = FailureKind::kFlat;
  const std::string scene = (dir.path() / "scene").string();
  simulate(o, scene);
  const StitchRun stitch = stitch_and_eval(scene, (dir.path() / "stitch").string(), mode(TemporalMode::kStitching, true));
  const StitchRun fused = stitch_and_eval(scene, (dir.path() / "fused").string(), mode(TemporalMode::kFused, true));
  print("flat burst, per-frame stitching", stitch.eval);
  print("flat burst, fused", fused.eval);
  EXPECT_EQ(fused.eval.sources_prior, 5);  // honestly marked: placed by telemetry
  EXPECT_GT(stitch.eval.composited.max, 10.0);
  EXPECT_LT(fused.eval.composited.max, 2.0);
  EXPECT_EQ(fused.eval.success_rate, 1.0);
}

}  // namespace
}  // namespace skystitch
