#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <random>

#include "skystitch/align/global_alignment.h"
#include "skystitch/align/overlap_graph.h"
#include "skystitch/align/telemetry_consistency.h"
#include "skystitch/estimate/testing.h"
#include "skystitch/geometry/homography.h"

namespace skystitch {
namespace {

constexpr int kW = 640, kH = 512;

// A rows x cols grid of cameras, each a similarity into the panorama; neighbours overlap by half.
// A rows x cols formation whose neighbours overlap by `overlap` (share of a frame side).
std::vector<Eigen::Matrix3d> grid_truth(int rows, int cols, uint64_t seed, double overlap = 0.5) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> jitter(0, 1);
  std::vector<Eigen::Matrix3d> t;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const double a = 0.02 * jitter(rng), s = 1.0 + 0.01 * jitter(rng);
      Eigen::Matrix3d m;
      m << s * std::cos(a), -s * std::sin(a), 100 + c * kW * (1 - overlap) + 3 * jitter(rng), s * std::sin(a),
          s * std::cos(a), 100 + r * kH * (1 - overlap) + 3 * jitter(rng), 1e-6 * jitter(rng), 1e-6 * jitter(rng), 1;
      t.push_back(m);
    }
  }
  return t;
}

std::vector<Eigen::Vector2d> samples() {
  std::vector<Eigen::Vector2d> p;
  for (int y = 0; y < 5; ++y)
    for (int x = 0; x < 5; ++x) p.emplace_back(kW * (x + 0.5) / 5, kH * (y + 0.5) / 5);
  return p;
}

// Pairs from the truth (with a small error each), priors off by tens of pixels.
void make_problem(const std::vector<Eigen::Matrix3d>& truth, double pair_noise, uint64_t seed,
                  std::vector<SourcePrior>* priors, std::vector<PairConstraint>* pairs) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0, 1);
  std::vector<SourceFootprint> fps;
  for (const Eigen::Matrix3d& t : truth) {
    Eigen::Matrix3d off = Eigen::Matrix3d::Identity();
    off(0, 2) = 60 * n01(rng), off(1, 2) = 60 * n01(rng);
    priors->push_back({true, off * t, kW, kH});
    fps.push_back({true, t, kW, kH});
  }
  for (const CandidatePair& c : candidate_pairs(fps, 0.1)) {
    PairConstraint p;
    p.a = c.a, p.b = c.b;
    Eigen::Matrix3d e = Eigen::Matrix3d::Identity();
    e(0, 2) = pair_noise * n01(rng), e(1, 2) = pair_noise * n01(rng);
    p.b_from_a = e * truth[c.b].inverse() * truth[c.a];
    for (const Eigen::Vector2d& x : samples()) {
      const Eigen::Vector2d y = apply_homography(p.b_from_a, x);
      if (y.x() >= 0 && y.y() >= 0 && y.x() < kW && y.y() < kH) p.points_a.push_back(x);
    }
    pairs->push_back(p);
  }
}

// Worst relative error over all overlapping pairs, pixels of b, at the sample points.
double worst_relative(const std::vector<Eigen::Matrix3d>& truth, const std::vector<Eigen::Matrix3d>& est,
                      const std::vector<PairConstraint>& pairs) {
  double worst = 0;
  for (const PairConstraint& p : pairs) {
    const Eigen::Matrix3d t = truth[p.b].inverse() * truth[p.a];
    const Eigen::Matrix3d e = est[p.b].inverse() * est[p.a];
    for (const Eigen::Vector2d& x : p.points_a)
      worst = std::max(worst, (apply_homography(t, x) - apply_homography(e, x)).norm());
  }
  return worst;
}

TEST(CandidatePairs, FromFootprintOverlapOnly) {
  const auto truth = grid_truth(2, 3, 1);
  std::vector<SourceFootprint> fps;
  for (const auto& t : truth) fps.push_back({true, t, kW, kH});
  const auto pairs = candidate_pairs(fps, 0.2);
  // Half-overlapping grid: 3 + 4 neighbour pairs at ~50 %, the 4 diagonals at ~25 %, none further.
  EXPECT_EQ(pairs.size(), 11u);
  for (const CandidatePair& p : pairs) {
    EXPECT_LT(p.a, p.b);
    EXPECT_GT(p.overlap, 0.2);
    EXPECT_LT(p.overlap, 0.6);
  }
  fps[0].valid = false;
  EXPECT_LT(candidate_pairs(fps, 0.2).size(), 11u);
}

TEST(CandidatePairs, StrongestPairsGrowLinearlyAndKeepTheFormationConnected) {
  // 2 x C grids at 80 % overlap: every source overlaps most others, so all pairs grow as N^2.
  for (int cols : {3, 6, 12}) {
    const auto truth = grid_truth(2, cols, 1, 0.8);
    std::vector<SourceFootprint> fps;
    for (const auto& t : truth) fps.push_back({true, t, kW, kH});
    const auto all = candidate_pairs(fps, 0.1);
    const auto kept = strongest_pairs(all, 4);
    const int n = 2 * cols;
    EXPECT_LE(static_cast<int>(kept.size()), 4 * n);
    EXPECT_GT(all.size(), kept.size());
    // Each source keeps its four strongest overlaps (or all it has).
    std::vector<int> degree(n, 0);
    for (const CandidatePair& p : kept) ++degree[p.a], ++degree[p.b];
    for (int s = 0; s < n; ++s) EXPECT_GE(degree[s], 4) << s;
    // Connected: a walk from source 0 reaches every source.
    std::vector<char> seen(n, 0);
    std::vector<int> todo{0};
    seen[0] = 1;
    while (!todo.empty()) {
      const int s = todo.back();
      todo.pop_back();
      for (const CandidatePair& p : kept) {
        const int other = p.a == s ? p.b : p.b == s ? p.a : -1;
        if (other >= 0 && !seen[other]) seen[other] = 1, todo.push_back(other);
      }
    }
    for (int s = 0; s < n; ++s) EXPECT_TRUE(seen[s]) << s;
    // Sorted as candidate_pairs sorts, and every kept pair is one of the candidates.
    for (size_t k = 1; k < kept.size(); ++k)
      EXPECT_TRUE(std::make_pair(kept[k - 1].a, kept[k - 1].b) < std::make_pair(kept[k].a, kept[k].b));
  }
  EXPECT_EQ(strongest_pairs({{0, 1, 0.5}, {0, 2, 0.2}}, 0).size(), 2u);  // 0: all
}

class AlignBoth : public ::testing::TestWithParam<AlignMethod> {};

TEST_P(AlignBoth, MakesPairsAgreeDespiteBadPriors) {
  const auto truth = grid_truth(2, 4, 2);
  std::vector<SourcePrior> priors;
  std::vector<PairConstraint> pairs;
  make_problem(truth, 0.05, 3, &priors, &pairs);
  std::vector<Eigen::Matrix3d> prior_h;
  for (const auto& p : priors) prior_h.push_back(p.pano_from_cam);
  ASSERT_GT(worst_relative(truth, prior_h, pairs), 50.0);
  AlignOptions o;
  o.method = GetParam();
  const AlignReport r = align_sources(priors, pairs, o);
  for (SourceState s : r.state) EXPECT_EQ(s, SourceState::kStitched);
  EXPECT_LT(worst_relative(truth, r.pano_from_cam, pairs), GetParam() == AlignMethod::kJointLeastSquares ? 0.3 : 0.6);
}

INSTANTIATE_TEST_SUITE_P(Methods, AlignBoth, ::testing::Values(AlignMethod::kJointLeastSquares, AlignMethod::kLoopClosing));

TEST(Align, JointLeastSquaresCentresTheFormationOnThePriors) {
  const auto truth = grid_truth(2, 3, 4);
  std::vector<SourcePrior> priors;
  std::vector<PairConstraint> pairs;
  make_problem(truth, 0.0, 5, &priors, &pairs);
  const AlignReport r = align_sources(priors, pairs, AlignOptions{});
  // Exact pairs: the formation moves as one, to the mean of the priors' offsets.
  Eigen::Vector2d mean_prior = Eigen::Vector2d::Zero(), mean_est = Eigen::Vector2d::Zero();
  const Eigen::Vector2d c(kW / 2.0, kH / 2.0);
  for (size_t s = 0; s < truth.size(); ++s) {
    mean_prior += apply_homography(priors[s].pano_from_cam, c) - apply_homography(truth[s], c);
    mean_est += apply_homography(r.pano_from_cam[s], c) - apply_homography(truth[s], c);
  }
  EXPECT_LT((mean_prior - mean_est).norm() / truth.size(), 2.0) << "steps " << r.steps;
  EXPECT_LT(r.pair_rms_px, 0.01);
}

// Pairs that all see an elevated plane (a canopy half way up to the camera): each footprint would
// shrink to 0.5 about its centre. The priors say the altitude gives full size; held to
// max_scale_error, the sources keep it; without the hold the pairs shrink the survey.
TEST(Align, TheScaleStaysTiedToTheAltitudeWhenThePairsSayOtherwise) {
  const auto truth = grid_truth(2, 4, 7);
  std::vector<SourcePrior> priors;
  std::vector<PairConstraint> pairs;
  make_problem(truth, 0.0, 8, &priors, &pairs);
  const Eigen::Vector2d c(kW / 2.0, kH / 2.0);
  std::vector<Eigen::Matrix3d> canopy;
  for (const Eigen::Matrix3d& t : truth) {
    const Eigen::Vector2d at = apply_homography(t, c);
    Eigen::Matrix3d shrink = Eigen::Matrix3d::Identity();
    shrink(0, 0) = shrink(1, 1) = 0.5;
    shrink(0, 2) = 0.5 * at.x(), shrink(1, 2) = 0.5 * at.y();
    canopy.push_back(shrink * t);
  }
  for (PairConstraint& p : pairs) p.b_from_a = canopy[p.b].inverse() * canopy[p.a];
  for (SourcePrior& p : priors) p.sigma_px = 20.0;
  AlignOptions free;
  free.max_scale_error = 0.0;
  const AlignReport shrunk = align_sources(priors, pairs, free);
  const AlignReport held = align_sources(priors, pairs, AlignOptions{});
  double free_max = 0, held_worst = 0, held_mean = 0;
  for (size_t s = 0; s < truth.size(); ++s) {
    free_max = std::max(free_max, scale_against_prior(shrunk.pano_from_cam[s], priors[s]));
    const double h = scale_against_prior(held.pano_from_cam[s], priors[s]);
    held_worst = std::max(held_worst, std::abs(h - 1.0));
    held_mean += h / static_cast<double>(truth.size());
  }
  std::printf("[ align ] canopy pairs: scale free at most %.3f, held within %.4f of the priors (%d sources held)\n",
              free_max, held_worst, held.scale_held);
  EXPECT_LT(free_max, 0.95);
  EXPECT_EQ(shrunk.scale_held, 0);
  EXPECT_LE(std::abs(held_mean - 1.0), AlignOptions{}.max_scale_error);
  EXPECT_LT(held_worst, 2 * AlignOptions{}.max_scale_error);
  EXPECT_GT(held.scale_held, 0);
  // Pairs that agree with the priors' scale hold nothing.
  std::vector<PairConstraint> exact;
  std::vector<SourcePrior> exact_priors;
  make_problem(truth, 0.05, 9, &exact_priors, &exact);
  EXPECT_EQ(align_sources(exact_priors, exact, AlignOptions{}).scale_held, 0);
}

// A flagged source (its yaw reversed, its GPS fine) has no prior but its centre: the formation
// follows that centre as it follows the other sources' priors.
TEST(Align, AFlaggedSourceKeepsItsGpsCentre) {
  const auto truth = grid_truth(1, 3, 10);
  std::vector<SourcePrior> priors;
  std::vector<PairConstraint> pairs;
  make_problem(truth, 0.0, 11, &priors, &pairs);
  const Eigen::Vector2d c(kW / 2.0, kH / 2.0);
  for (size_t s = 0; s < truth.size(); ++s) {
    priors[s].pano_from_cam = truth[s];
    priors[s].sigma_px = 10.0;
  }
  priors[1].valid = false;
  priors[1].start_only = true;
  const AlignReport without = align_sources(priors, pairs, AlignOptions{});
  priors[1].centre_valid = true;
  priors[1].centre = apply_homography(truth[1], c) + Eigen::Vector2d(30.0, 0.0);
  const AlignReport with = align_sources(priors, pairs, AlignOptions{});
  const double moved_without = (apply_homography(without.pano_from_cam[1], c) - apply_homography(truth[1], c)).x();
  const double moved_with = (apply_homography(with.pano_from_cam[1], c) - apply_homography(truth[1], c)).x();
  EXPECT_LT(std::abs(moved_without), 0.5);
  EXPECT_NEAR(moved_with, 10.0, 1.0);  // a third of the way: three equal centre terms, exact pairs
}

// One pair 40 px off among exact ones: it is weighed down and the others stay exact, instead of its
// error being spread over the formation.
TEST(Align, APairThatDisagreesWithTheRestLosesItsWeight) {
  const auto truth = grid_truth(2, 4, 12);
  std::vector<SourcePrior> priors;
  std::vector<PairConstraint> pairs;
  make_problem(truth, 0.0, 13, &priors, &pairs);
  ASSERT_GT(pairs.size(), 8u);
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
  shift(0, 2) = 40.0;
  pairs[3].b_from_a = shift * pairs[3].b_from_a;
  const AlignReport r = align_sources(priors, pairs, AlignOptions{});
  std::vector<PairConstraint> good = pairs;
  good.erase(good.begin() + 3);
  const double worst_good = worst_relative(truth, r.pano_from_cam, good);
  std::printf("[ align ] one pair 40 px off: the others at most %.3f px off the truth\n", worst_good);
  EXPECT_LT(worst_good, 1.0);
}

// Pairs given as correspondences (points_b), as the station gives them for photos: a fifth of
// every pair's points lie off the plane (trees: 25 px off where the plane puts them, in one
// direction per pair), the rest exact. Weighed point by point, the off-plane points lose their pull
// and the placements keep the plane; a fit of every point alike would carry a fifth of the offset
// (5 px) into each pair.
TEST(Align, CorrespondencesOffThePlaneLoseTheirPullPointByPoint) {
  const auto truth = grid_truth(2, 4, 21);
  std::vector<SourcePrior> priors;
  std::vector<PairConstraint> pairs;
  make_problem(truth, 0.0, 22, &priors, &pairs);
  ASSERT_GT(pairs.size(), 8u);
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<PairConstraint> exact_pairs;
  for (size_t k = 0; k < pairs.size(); ++k) {
    PairConstraint& p = pairs[k];
    const Eigen::Matrix3d b_from_a = p.b_from_a;
    p.points_a.clear();
    const double angle = 2.0 * k;  // each pair's trees lean their own way
    const Eigen::Vector2d lean(25 * std::cos(angle), 25 * std::sin(angle));
    for (int q = 0; p.points_a.size() < 60 && q < 5000; ++q) {
      const Eigen::Vector2d x(u(rng) * kW, u(rng) * kH);
      const Eigen::Vector2d y = apply_homography(b_from_a, x);
      if (y.x() < 0 || y.y() < 0 || y.x() >= kW || y.y() >= kH) continue;
      p.points_a.push_back(x);
      p.points_b.push_back(p.points_a.size() % 5 == 0 ? Eigen::Vector2d(y + lean) : y);
    }
    ASSERT_EQ(p.points_a.size(), 60u);
    PairConstraint e = p;
    e.points_b.clear();
    exact_pairs.push_back(e);  // for worst_relative: the plane's points
  }
  const AlignReport r = align_sources(priors, pairs, AlignOptions{});
  const double worst = worst_relative(truth, r.pano_from_cam, exact_pairs);
  std::printf("[ align ] a fifth of each pair's points 25 px off the plane: placements at most %.3f px off\n", worst);
  EXPECT_LT(worst, 1.0);
}

TEST(Align, SourcesWithoutPairsKeepTheirPriorOrGoMissing) {
  const auto truth = grid_truth(1, 3, 6);
  std::vector<SourcePrior> priors;
  std::vector<PairConstraint> pairs;
  make_problem(truth, 0.0, 7, &priors, &pairs);
  // Keep only the pair 0-1; source 2 has a prior; then take source 2's prior away too.
  pairs.erase(std::remove_if(pairs.begin(), pairs.end(), [](const PairConstraint& p) { return p.b == 2; }), pairs.end());
  for (AlignMethod m : {AlignMethod::kJointLeastSquares, AlignMethod::kLoopClosing}) {
    AlignOptions o;
    o.method = m;
    AlignReport r = align_sources(priors, pairs, o);
    EXPECT_EQ(r.state[0], SourceState::kStitched);
    EXPECT_EQ(r.state[2], SourceState::kPrior);
    EXPECT_LT((r.pano_from_cam[2] - priors[2].pano_from_cam).norm(), 1e-6);
    priors[2].valid = false;
    r = align_sources(priors, pairs, o);
    EXPECT_EQ(r.state[2], SourceState::kMissing);
    priors[2].valid = true;
  }
}

TEST(Align, FractionalCorrectionInterpolatesFromIdentity) {
  Eigen::Matrix3d e;
  e << 1.01 * std::cos(0.03), -std::sin(0.03), 4.0, std::sin(0.03), 0.99 * std::cos(0.03), -2.0, 1e-6, 2e-6, 1;
  EXPECT_LT((fractional_correction(e, 0.0) - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_LT((fractional_correction(e, 1.0) - e).norm(), 1e-9);
  const Eigen::Matrix3d half = fractional_correction(e, 0.5);
  EXPECT_NEAR(half(0, 2), 2.0, 1e-12);
  // Two halves compose to nearly the whole (small corrections commute to first order).
  EXPECT_LT((apply_homography(half * half, {300, 200}) - apply_homography(e, {300, 200})).norm(), 0.05);
}

// Temporal priors outweigh GPS priors 80 px off; a source without pairs follows its own.
TEST(Align, AlignmentFollowsTemporalPriorsAndMarksFlowOnlySourcesPredicted) {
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


// ---- Telemetry against the images (telemetry_consistency.h) ----

namespace consistency {

// A 3 x 4 formation with exact pairs; priors the truth moved by ~1 sigma of GPS (20 px), except
// where `corrupt` changes one.
struct Problem {
  std::vector<ConsistencySource> sources;
  std::vector<PairConstraint> pairs;
};

Problem make(uint64_t seed) {
  const std::vector<Eigen::Matrix3d> truth = grid_truth(3, 4, seed);
  std::vector<SourcePrior> priors;
  Problem p;
  make_problem(truth, 0.0, seed, &priors, &p.pairs);
  std::mt19937_64 rng(seed + 7);
  std::normal_distribution<double> n01(0, 1);
  for (const Eigen::Matrix3d& t : truth) {
    Eigen::Matrix3d off = Eigen::Matrix3d::Identity();
    off(0, 2) = 20 * n01(rng), off(1, 2) = 20 * n01(rng);
    p.sources.push_back({true, off * t, kW, kH, 20.0});
  }
  return p;
}

// Turns source s's prior by `deg` about its image centre.
void turn(ConsistencySource* s, double deg) {
  const Eigen::Vector2d c = apply_homography(s->prior_pano_from_cam, {(kW - 1) / 2.0, (kH - 1) / 2.0});
  const double a = deg * M_PI / 180.0;
  Eigen::Matrix3d r;
  r << std::cos(a), -std::sin(a), c.x() - std::cos(a) * c.x() + std::sin(a) * c.y(), std::sin(a), std::cos(a),
      c.y() - std::sin(a) * c.x() - std::cos(a) * c.y(), 0, 0, 1;
  s->prior_pano_from_cam = r * s->prior_pano_from_cam;
}

TEST(TelemetryConsistency, ConsistentPriorsFlagNothing) {
  for (uint64_t seed : {1, 2, 3}) {
    const Problem p = make(seed);
    const auto d = check_sources(p.sources, p.pairs, ConsistencyOptions{});
    for (size_t s = 0; s < d.size(); ++s) {
      EXPECT_TRUE(d[s].checked) << s;
      EXPECT_FALSE(d[s].flagged) << s << ": " << d[s].sigmas << " sigmas";
      EXPECT_LT(d[s].position_px, 5 * 20.0);
      EXPECT_LT(std::abs(d[s].rotation_deg), 2.0);
    }
  }
}

TEST(TelemetryConsistency, AReversedYawIsFlaggedWithItsSize) {
  Problem p = make(4);
  turn(&p.sources[5], 180.0);
  turn(&p.sources[6], 180.0);  // two neighbours wrong alike still agree only with each other
  const auto d = check_sources(p.sources, p.pairs, ConsistencyOptions{});
  for (size_t s = 0; s < d.size(); ++s) {
    EXPECT_TRUE(d[s].checked) << s;
    if (s == 5 || s == 6) {
      EXPECT_TRUE(d[s].flagged) << s;
      EXPECT_NEAR(std::abs(d[s].rotation_deg), 180.0, 3.0) << s;
      // Where the pairs put it: its true centre, within the GPS noise of the gauge.
      EXPECT_LT((apply_homography(d[s].placed_pano_from_cam, {kW / 2.0, kH / 2.0}) -
                 apply_homography(p.sources[s].prior_pano_from_cam, {kW / 2.0, kH / 2.0}))
                    .norm(),
                60.0)
          << d[s].position_px << " " << d[s].rotation_deg << " " << d[s].scale;
    } else {
      EXPECT_FALSE(d[s].flagged) << s;
    }
  }
  // Within a few degrees of the compass's stated sigma nothing is flagged.
  Problem q = make(4);
  turn(&q.sources[5], 8.0);
  for (const Disagreement& x : check_sources(q.sources, q.pairs, ConsistencyOptions{})) EXPECT_FALSE(x.flagged);
}

TEST(TelemetryConsistency, AGpsJumpIsFlaggedAndAPairAloneFlagsNothing) {
  Problem p = make(5);
  Eigen::Matrix3d jump = Eigen::Matrix3d::Identity();
  jump(0, 2) = 400;  // 20 sigmas
  p.sources[2].prior_pano_from_cam = jump * p.sources[2].prior_pano_from_cam;
  const auto d = check_sources(p.sources, p.pairs, ConsistencyOptions{});
  for (size_t s = 0; s < d.size(); ++s) EXPECT_EQ(d[s].flagged, s == 2) << s;
  EXPECT_NEAR(d[2].position_px, 400.0, 60.0);
  // The pair check sees the same jump in the pair alone.
  for (const PairConstraint& c : p.pairs) {
    const Disagreement pd = check_pair(p.sources[c.a], p.sources[c.b], c.b_from_a, ConsistencyOptions{});
    if (c.a == 2 || c.b == 2) {
      EXPECT_GT(pd.sigmas, 5.0);
    } else {
      EXPECT_LT(pd.sigmas, 5.0);
    }
  }
  // Two sources only: which one is wrong cannot be told.
  std::vector<ConsistencySource> two{p.sources[1], p.sources[2]};
  std::vector<PairConstraint> one;
  for (PairConstraint c : p.pairs)
    if (c.a == 1 && c.b == 2) one.push_back({0, 1, c.b_from_a, c.points_a, 1.0, false});
  ASSERT_EQ(one.size(), 1u);
  for (const Disagreement& x : check_sources(two, one, ConsistencyOptions{})) EXPECT_FALSE(x.flagged);
}

}  // namespace consistency

}  // namespace
}  // namespace skystitch
