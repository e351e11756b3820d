// The temporal stage (issue 4): eq. 10, the search radius, the rotation filter, the translation
// solve, temporal priors in the alignment, and the checks on simulated scenes.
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

#include "skystitch/align/global_alignment.h"
#include "skystitch/estimate/testing.h"
#include "skystitch/eval/stitch_eval.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/rotation.h"
#include "skystitch/pipeline/temporal.h"
#include "skystitch/pipeline/testing.h"
#include "skystitch/util/statistics.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;
using testing::grid_scene;
using testing::quiet_run;
using testing::read_jsonl;
using testing::simulate;

const CameraIntrinsics kCamera = intrinsics_from_diagonal_fov(1280, 1024, 62.3);

CameraPose pose(double e, double n, double alt, double roll, double pitch, double yaw) {
  CameraPose p;
  p.position = {e, n, alt};
  p.enu_from_cam = enu_from_camera({roll, pitch, yaw}, default_body_from_camera());
  return p;
}

// cam_b_from_cam_a of two cameras over the ground plane.
Eigen::Matrix3d pair_of(const CameraPose& a, const CameraPose& b) {
  return normalize_homography(cam_from_ground(kCamera.camera_matrix, b) * ground_from_cam(kCamera.camera_matrix, a));
}

TEST(Temporal, Eq10PredictsTheNextPairExactlyFromTheFlows) {
  const CameraPose a0 = pose(0, 0, 20, 2, -1, 3), b0 = pose(6, 1, 21, -1, 2, 1);
  const CameraPose a1 = pose(0.3, -0.1, 20.1, 3.5, -0.2, 3.4), b1 = pose(5.8, 1.2, 20.9, -2, 2.8, 0.7);
  const Eigen::Matrix3d flow_a = pair_of(a0, a1), flow_b = pair_of(b0, b1);  // cam_now_from_cam_prev
  const Eigen::Matrix3d predicted = predict_pair(pair_of(a0, b0), flow_a, flow_b);
  EXPECT_LT(testing::homography_rms(predicted, pair_of(a1, b1), 0, 0, 1279, 1023, 16), 1e-6);
  // A wrong flow gives a wrong prediction: the test can tell.
  EXPECT_GT(testing::homography_rms(predict_pair(pair_of(a0, b0), flow_b, flow_a), pair_of(a1, b1), 0, 0, 1279, 1023, 16),
            1.0);
}

TEST(Temporal, SearchRadiusFollowsTheResidualWithinItsBounds) {
  TemporalOptions o;  // gain 3, margin 8, floor 16
  EXPECT_DOUBLE_EQ(next_search_radius(0.5, 200, o), 16.0);
  EXPECT_DOUBLE_EQ(next_search_radius(4.0, 200, o), 20.0);
  EXPECT_DOUBLE_EQ(next_search_radius(100.0, 200, o), 200.0);
  EXPECT_DOUBLE_EQ(next_search_radius(std::nan(""), 200, o), 200.0);
  EXPECT_DOUBLE_EQ(next_search_radius(-1.0, 200, o), 200.0);
}

// A camera turning by known steps (the flow is exact), measured each step with 0.5 degree noise:
// the filter's rotation error must be well below the measurements'.
TEST(Temporal, RotationFilterSmoothsNoisyMeasurements) {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.5 * M_PI / 180 / std::sqrt(3.0));
  Eigen::Matrix3d truth = enu_from_camera({1, 2, 30}, default_body_from_camera());
  Eigen::Matrix3d filtered = truth;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity() * std::pow(0.5 * M_PI / 180, 2);
  double raw = 0, smooth = 0;
  const int steps = 300;
  for (int k = 0; k < steps; ++k) {
    const Eigen::Matrix3d turn = Eigen::AngleAxisd(0.01 * std::sin(k * 0.1), Eigen::Vector3d(0.3, -0.5, 0.8).normalized())
                                     .toRotationMatrix();
    truth = turn * truth;
    const Eigen::Vector3d e(noise(rng), noise(rng), noise(rng));
    const Eigen::Matrix3d measured = Eigen::AngleAxisd(e.norm(), e.normalized()).toRotationMatrix() * truth;
    const RotationFilterStep step = rotation_filter(turn * filtered, covariance, 0.02 * M_PI / 180, measured, 0.5 * M_PI / 180);
    filtered = step.rotation;
    covariance = step.covariance;
    raw += std::pow(Eigen::AngleAxisd(measured * truth.transpose()).angle(), 2);
    smooth += std::pow(Eigen::AngleAxisd(filtered * truth.transpose()).angle(), 2);
  }
  EXPECT_LT(std::sqrt(smooth / steps), 0.3 * std::sqrt(raw / steps));
  EXPECT_LT(covariance.trace(), std::pow(0.5 * M_PI / 180, 2));
}

// With the rotations known, the camera centres follow from the pairs' ground agreement; priors off
// by half a metre only decide where the formation sits as a whole.
TEST(Temporal, CentresFromPairsWithKnownRotations) {
  const std::vector<CameraPose> truth = {pose(0, 0, 20, 2, -1, 3), pose(7, 0.5, 21, -1, 2, 1), pose(3, 6, 19.5, 1, 1, 2)};
  std::vector<Eigen::Matrix3d> k(3, kCamera.camera_matrix), r;
  for (const CameraPose& p : truth) r.push_back(p.enu_from_cam);
  std::vector<CentrePair> pairs;
  for (const auto& [a, b] : {std::pair{0, 1}, std::pair{0, 2}, std::pair{1, 2}}) {
    CentrePair p{a, b, {}, {}, 1.0};
    const Eigen::Matrix3d h = pair_of(truth[a], truth[b]);
    for (int y = 100; y < 1024; y += 200)
      for (int x = 100; x < 1280; x += 200) {
        const Eigen::Vector2d u(x, y), v = apply_homography(h, u);
        if (v.x() < 0 || v.y() < 0 || v.x() > 1279 || v.y() > 1023) continue;
        p.pixels_a.push_back(u);
        p.pixels_b.push_back(v);
      }
    ASSERT_GE(p.pixels_a.size(), 4u);
    pairs.push_back(p);
  }
  std::vector<Eigen::Vector3d> centres = {truth[0].position + Eigen::Vector3d(0.5, -0.4, 0),
                                          truth[1].position + Eigen::Vector3d(-0.3, 0.5, 0),
                                          truth[2].position + Eigen::Vector3d(0.4, 0.2, 0)};
  ASSERT_TRUE(solve_centres(k, r, {1, 1, 1}, pairs, 0.005, 2.0, &centres));
  for (int s = 1; s < 3; ++s) {
    const Eigen::Vector3d rel = centres[s] - centres[0], true_rel = truth[s].position - truth[0].position;
    EXPECT_LT((rel - true_rel).norm(), 0.03) << s;  // priors 0.5 m apart leak ~2 % through the weakly seen altitude
  }
  // The formation sits at the mean of its priors.
  const Eigen::Vector3d mean = (centres[0] + centres[1] + centres[2]) / 3;
  const Eigen::Vector3d true_mean = (truth[0].position + truth[1].position + truth[2].position) / 3;
  EXPECT_LT((mean - true_mean - Eigen::Vector3d(0.2, 0.1, 0) / 1.0).head<2>().norm(), 0.05);
}

// Temporal priors outweigh GPS priors 80 px off; a source without pairs follows its own.
TEST(Temporal, AlignmentFollowsTemporalPriorsAndMarksFlowOnlySourcesPredicted) {
  auto pano = [](double dx, double dy) {
    Eigen::Matrix3d m;
    m << 0.5, 0, dx, 0, 0.5, dy, 0, 0, 1;
    return m;
  };
  const std::vector<Eigen::Matrix3d> truth = {pano(0, 0), pano(400, 20), pano(2000, 0)};
  std::vector<SourcePrior> priors(3);
  for (int s = 0; s < 3; ++s) {
    priors[s] = {true, truth[s], 1280, 1024};
    priors[s].pano_from_cam(0, 2) += 80;  // GPS error
    priors[s].temporal_valid = true;
    priors[s].temporal_pano_from_cam = truth[s];
  }
  PairConstraint c;
  c.a = 0;
  c.b = 1;
  c.b_from_a = truth[1].inverse() * truth[0];
  for (int y = 100; y < 1000; y += 200)
    for (int x = 900; x < 1280; x += 100) c.points_a.emplace_back(x, y);
  const AlignReport r = align_sources(priors, {c}, AlignOptions{});
  EXPECT_EQ(r.state[0], SourceState::kStitched);
  EXPECT_EQ(r.state[1], SourceState::kStitched);
  EXPECT_EQ(r.state[2], SourceState::kPredicted);
  for (int s = 0; s < 3; ++s) EXPECT_LT(testing::homography_rms(r.pano_from_cam[s], truth[s], 0, 0, 1279, 1023, 8), 0.5) << s;
  // Without temporal priors the formation sits on the GPS priors, 80 px off.
  for (SourcePrior& p : priors) p.temporal_valid = false;
  const AlignReport g = align_sources(priors, {c}, AlignOptions{});
  EXPECT_GT(testing::homography_rms(g.pano_from_cam[0], truth[0], 0, 0, 1279, 1023, 8), 60.0);
  EXPECT_EQ(g.state[2], SourceState::kPrior);
}

// ---- The checks on simulated scenes ----

struct StitchRun {
  EvalReport eval;
  std::vector<nlohmann::json> frames;
};

StitchRun stitch_and_eval(const std::string& scene, const std::string& out, const StitchRunOptions& o) {
  StitchRun run;
  auto summary = stitch_scene(scene, out, o);
  EXPECT_TRUE(summary.ok()) << summary.status().message();
  if (!summary.ok()) return run;
  auto report = evaluate_stitch(scene, out, EvalOptions{});
  EXPECT_TRUE(report.ok()) << report.status().message();
  if (report.ok()) run.eval = *report;
  run.frames = read_jsonl(out + "/frames.jsonl");
  return run;
}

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
    simulate(o, scene());
  }
  static void TearDownTestSuite() { dir_.reset(); }
  static std::string scene() { return (dir_->path() / "scene").string(); }
  static std::string out(const std::string& name) { return (dir_->path() / name).string(); }
  static std::unique_ptr<testing::TempDir> dir_;
};
std::unique_ptr<testing::TempDir> WindScene::dir_;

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
    int row = -1;
    while (std::getline(in, line)) {
      if (row < 10 || row > 12) kept << line << '\n';
      ++row;
    }
    in.close();
    std::ofstream(copy + "/uav01.csv", std::ios::trunc) << kept.str();
  }
  StitchRunOptions o = mode(TemporalMode::kFused, false);
  o.max_frames = 16;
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
TEST(Temporal, RecoveryDeliversFramesThroughBlurBursts) {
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
TEST(Temporal, FlatFramesFallBackToTheDriftCompensatedPrior) {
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
