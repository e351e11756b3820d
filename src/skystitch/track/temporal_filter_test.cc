// The temporal filter (track/temporal_filter.h): eq. 10, the search radius, the rotation filter and
// the translation solve, then the filter's bookkeeping step by step: prediction, drift
// compensation, verified radii, recovery, extrapolation and the paper's MEKF fusion.
#include "skystitch/track/temporal_filter.h"

#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "skystitch/estimate/testing.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/rotation.h"

namespace skystitch {
namespace {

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

TEST(TemporalFilter, Eq10PredictsTheNextPairExactlyFromTheFlows) {
  const CameraPose a0 = pose(0, 0, 20, 2, -1, 3), b0 = pose(6, 1, 21, -1, 2, 1);
  const CameraPose a1 = pose(0.3, -0.1, 20.1, 3.5, -0.2, 3.4), b1 = pose(5.8, 1.2, 20.9, -2, 2.8, 0.7);
  const Eigen::Matrix3d flow_a = pair_of(a0, a1), flow_b = pair_of(b0, b1);  // cam_now_from_cam_prev
  const Eigen::Matrix3d predicted = predict_pair(pair_of(a0, b0), flow_a, flow_b);
  EXPECT_LT(testing::homography_rms(predicted, pair_of(a1, b1), 0, 0, 1279, 1023, 16), 1e-6);
  // A wrong flow gives a wrong prediction: the test can tell.
  EXPECT_GT(testing::homography_rms(predict_pair(pair_of(a0, b0), flow_b, flow_a), pair_of(a1, b1), 0, 0, 1279, 1023, 16),
            1.0);
}

TEST(TemporalFilter, SearchRadiusFollowsTheResidualWithinItsBounds) {
  TemporalOptions o;  // gain 3, margin 8, floor 16
  EXPECT_DOUBLE_EQ(next_search_radius(0.5, 200, o), 16.0);
  EXPECT_DOUBLE_EQ(next_search_radius(4.0, 200, o), 20.0);
  EXPECT_DOUBLE_EQ(next_search_radius(100.0, 200, o), 200.0);
  EXPECT_DOUBLE_EQ(next_search_radius(std::nan(""), 200, o), 200.0);
  EXPECT_DOUBLE_EQ(next_search_radius(-1.0, 200, o), 200.0);
}

// A camera turning by known steps (the flow is exact), measured each step with 0.5 degree noise:
// the filter's rotation error must be well below the measurements'.
TEST(TemporalFilter, RotationFilterSmoothsNoisyMeasurements) {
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
TEST(TemporalFilter, CentresFromPairsWithKnownRotations) {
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

Eigen::Matrix3d shift(double dx, double dy) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
  m(0, 2) = dx;
  m(1, 2) = dy;
  return m;
}

InterFrameMotion motion(int64_t from, const Eigen::Matrix3d& now_from_prev, int inliers = 200) {
  return {true, from, now_from_prev, inliers};
}

SourceOutcome placed(int64_t frame, const Eigen::Matrix3d& pano_from_cam, const Eigen::Matrix3d* prior = nullptr) {
  SourceOutcome o;
  o.present = true;
  o.frame = frame;
  o.placed = true;
  o.pano_from_cam = pano_from_cam;
  o.prior_valid = prior != nullptr;
  if (prior) o.prior_pano_from_cam = *prior;
  return o;
}

double distance(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return testing::homography_rms(normalize_homography(a), normalize_homography(b), 0, 0, 1279, 1023, 8);
}

TEST(TemporalFilter, PredictsFromTheFlowThatStartsAtItsFrame) {
  TemporalFilter f(TemporalOptions{}, 200);
  EXPECT_FALSE(f.predict(0, motion(4, shift(1, 0))));  // nothing held yet
  const Eigen::Matrix3d x = shift(100, 50) * Eigen::Matrix3d(Eigen::Vector3d(0.5, 0.5, 1).asDiagonal());
  f.advance({placed(5, x)}, {});
  const Eigen::Matrix3d flow = shift(3, -2);  // cam_6_from_cam_5
  const auto p = f.predict(0, motion(5, flow));
  ASSERT_TRUE(p);
  EXPECT_LT(distance(*p, x * flow.inverse()), 1e-9);
  EXPECT_FALSE(f.predict(0, motion(4, flow)));  // a flow from another frame does not chain
  InterFrameMotion failed = motion(5, flow);
  failed.valid = false;
  EXPECT_FALSE(f.predict(0, failed));
  EXPECT_FALSE(f.predict(1, motion(5, flow)));  // another source holds nothing
  f.reset();
  EXPECT_FALSE(f.predict(0, motion(5, flow)));
}

TEST(TemporalFilter, DriftCompensationCorrectsTheNextSearchPrior) {
  TemporalOptions o;
  TemporalFilter f(o, 200);
  const Eigen::Matrix3d prior = shift(120, 40), stitched = shift(100, 50);  // GPS 20 px east, 10 px south off
  f.advance({placed(5, stitched, &prior)}, {});
  const Eigen::Matrix3d next_prior = shift(123, 41);
  const auto corrected = f.corrected_prior(0, next_prior);
  ASSERT_TRUE(corrected);
  EXPECT_LT(distance(*corrected, shift(103, 51)), 1e-9);  // the same offset taken off
  EXPECT_FALSE(f.corrected_prior(1, next_prior));         // no stitched offset known for another source
  o.drift_compensation = false;
  TemporalFilter off(o, 200);
  off.advance({placed(5, stitched, &prior)}, {});
  EXPECT_FALSE(off.corrected_prior(0, next_prior));
  // A source placed without a usable prior keeps the offset it had.
  SourceOutcome no_prior = placed(6, shift(90, 50));
  f.advance({no_prior}, {});
  EXPECT_LT(distance(*f.corrected_prior(0, next_prior), shift(103, 51)), 1e-9);
}

TEST(TemporalFilter, VerifiedRadiusFollowsTheLastResidualAndResetsOnFailure) {
  TemporalFilter f(TemporalOptions{}, 200);  // gain 3, margin 8, floor 16
  PairOutcome p;
  p.a = 0, p.b = 1, p.accepted = true, p.frame_a = 5, p.frame_b = 5, p.prior_residual_px = 20;
  EXPECT_FALSE(f.verified_radius(0, 1));
  f.advance({}, {p});
  EXPECT_DOUBLE_EQ(*f.verified_radius(0, 1), 68.0);
  p.prior_residual_px = 0.5;
  f.advance({}, {p});
  EXPECT_DOUBLE_EQ(*f.verified_radius(0, 1), 16.0);
  p.prior_residual_px = 80;  // 3 x 80 + 8 is past the start: not verified
  f.advance({}, {p});
  EXPECT_FALSE(f.verified_radius(0, 1));
  p.prior_residual_px = 1;
  f.advance({}, {p});
  p.accepted = false;  // a failure resets it
  f.advance({}, {p});
  EXPECT_FALSE(f.verified_radius(0, 1));
  EXPECT_FALSE(f.verified_radius(1, 2));
}

TEST(TemporalFilter, RecoversAFailedPairWhileTheFlowsChainForAtMostMaxPredictedFrames) {
  TemporalOptions o;
  o.max_predicted_frames = 2;
  TemporalFilter f(o, 200);
  const Eigen::Matrix3d h = shift(-600, 3), fa = shift(2, 1), fb = shift(-1, 2);
  PairOutcome p;
  p.a = 0, p.b = 1, p.accepted = true, p.frame_a = 5, p.frame_b = 7, p.b_from_a = h, p.prior_residual_px = 1;
  f.advance({}, {p});
  const auto r = f.recover_pair(0, 1, motion(5, fa), motion(7, fb), 30);
  ASSERT_TRUE(r);
  EXPECT_LT(distance(*r, predict_pair(h, fa, fb)), 1e-9);
  EXPECT_FALSE(f.recover_pair(0, 1, motion(6, fa), motion(7, fb), 30));      // a's flow does not start at 5
  EXPECT_FALSE(f.recover_pair(0, 1, motion(5, fa, 10), motion(7, fb), 30));  // too few flow inliers
  EXPECT_FALSE(f.recover_pair(1, 2, motion(5, fa), motion(7, fb), 30));      // no history
  // Predicted twice in a row: the third prediction is refused.
  for (int k = 0; k < 2; ++k) {
    PairOutcome q = p;
    q.accepted = false, q.predicted = true, q.frame_a = 6 + k, q.frame_b = 8 + k, q.b_from_a = h;
    f.advance({}, {q});
    EXPECT_EQ(static_cast<bool>(f.recover_pair(0, 1, motion(6 + k, fa), motion(8 + k, fb), 30)), k == 0) << k;
  }
  o.recover_pairs = false;
  TemporalFilter no(o, 200);
  no.advance({}, {p});
  EXPECT_FALSE(no.recover_pair(0, 1, motion(5, fa), motion(7, fb), 30));
  o.recover_pairs = true;
  o.mode = TemporalMode::kFlow;
  TemporalFilter flow_only(o, 200);
  flow_only.advance({}, {p});
  EXPECT_FALSE(flow_only.recover_pair(0, 1, motion(5, fa), motion(7, fb), 30));
}

TEST(TemporalFilter, ExtrapolatesAMissingSourceForMaxExtrapolatedFrames) {
  TemporalOptions o;
  o.max_extrapolated_frames = 2;
  TemporalFilter f(o, 200);
  const Eigen::Matrix3d x = shift(300, 200), flow = shift(4, 0);
  f.advance({placed(5, x)}, {});
  SourceOutcome absent;  // no frame in the next sets
  for (int k = 1; k <= 2; ++k) {
    const auto e = f.extrapolate(0, 5, motion(4, flow));
    ASSERT_TRUE(e) << k;
    EXPECT_EQ(e->frame, 5);
    EXPECT_LT(distance(e->pano_from_cam, x), 1e-12);  // the last frame is shown where it was aligned
    Eigen::Matrix3d advanced = x;
    for (int j = 0; j < k; ++j) advanced = advanced * flow.inverse();
    EXPECT_LT(distance(e->advanced_pano_from_cam, advanced), 1e-9) << k;  // the camera now
    f.advance({absent}, {});
  }
  EXPECT_FALSE(f.extrapolate(0, 5, motion(4, flow)));  // missing longer than allowed
  TemporalFilter g(o, 200);
  g.advance({placed(5, x)}, {});
  EXPECT_FALSE(g.extrapolate(0, 4, motion(3, flow)));  // not the frame the filter holds
  o.late = LatePolicy::kDrop;
  TemporalFilter drop(o, 200);
  drop.advance({placed(5, x)}, {});
  EXPECT_FALSE(drop.extrapolate(0, 5, motion(4, flow)));
}

// The paper's fusion over two cameras above flat ground: exact placements stay exact, and a
// placement whose rotation is measured 0.5 degrees off is pulled back towards the flow's prediction.
TEST(TemporalFilter, MekfFusionKeepsExactPlacementsAndDampsANoisyOne) {
  PanoGround pano;
  pano.gsd_m = 0.02;
  pano.pano_from_ground << 1 / pano.gsd_m, 0, 1000, 0, -1 / pano.gsd_m, 800, 0, 0, 1;
  pano.ground_from_pano = pano.pano_from_ground.inverse();
  const Eigen::Matrix3d k = kCamera.camera_matrix;
  const std::vector<CameraPose> truth = {pose(0, 0, 20, 1, -1, 3), pose(7, 0.5, 20.5, -1, 2, 1)};
  auto placement = [&](const CameraPose& p) { return normalize_homography(pano.pano_from_ground * ground_from_cam(k, p)); };
  CentrePair pair{0, 1, {}, {}, 1.0};
  const Eigen::Matrix3d h = pair_of(truth[0], truth[1]);
  for (int y = 100; y < 1024; y += 200)
    for (int x = 700; x < 1280; x += 100) {
      pair.pixels_a.emplace_back(x, y);
      pair.pixels_b.push_back(apply_homography(h, {x, y}));
    }
  TemporalFilter f(TemporalOptions{}, 200);
  std::vector<MekfSource> in(2);
  for (int s = 0; s < 2; ++s) in[s] = {k, true, placement(truth[s])};
  ASSERT_TRUE(f.fuse_mekf(pano, {std::nullopt, std::nullopt}, {pair}, 0.02, &in));
  for (int s = 0; s < 2; ++s) EXPECT_LT(distance(in[s].pano_from_cam, placement(truth[s])), 1e-6) << s;
  f.advance({placed(0, in[0].pano_from_cam), placed(0, in[1].pano_from_cam)}, {});
  // Next frame: the cameras did not move (identity flows), camera 0's placement is measured turned.
  CameraPose noisy = truth[0];
  noisy.enu_from_cam = Eigen::AngleAxisd(0.5 * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix() * noisy.enu_from_cam;
  std::vector<MekfSource> next = {{k, true, placement(noisy)}, {k, true, placement(truth[1])}};
  const std::vector<std::optional<Eigen::Matrix3d>> predictions = {f.predict(0, motion(0, Eigen::Matrix3d::Identity())),
                                                                    f.predict(1, motion(0, Eigen::Matrix3d::Identity()))};
  ASSERT_TRUE(predictions[0] && predictions[1]);
  ASSERT_TRUE(f.fuse_mekf(pano, predictions, {pair}, 0.02, &next));
  const double raw = distance(placement(noisy), placement(truth[0]));
  const double fused = distance(next[0].pano_from_cam, placement(truth[0]));
  EXPECT_GT(raw, 5.0);
  EXPECT_LT(fused, 0.6 * raw) << "raw " << raw << " px, fused " << fused << " px";
}

TEST(TemporalFilter, OptionsNameTheField) {
  TemporalOptions o;
  o.predicted_pair_weight = 0;
  o.radius_gain = 0.5;
  EXPECT_EQ(o.check().message(), "predicted_pair_weight = 0: must be in (0, 1]; radius_gain = 0.5: must be >= 1");
  EXPECT_THROW(TemporalFilter(o, 200), std::invalid_argument);
  EXPECT_STREQ(temporal_mode_name(TemporalMode::kFused), "fused");
  EXPECT_STREQ(fusion_method_name(FusionMethod::kMekf), "mekf");
  EXPECT_STREQ(late_policy_name(LatePolicy::kDrop), "drop");
}

}  // namespace
}  // namespace skystitch
