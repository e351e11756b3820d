#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <random>

#include "skystitch/estimate/homography_estimator.h"
#include "skystitch/estimate/ransac.h"
#include "skystitch/estimate/testing.h"
#include "skystitch/geometry/homography.h"

namespace skystitch {
namespace {

struct Problem {
  Eigen::Matrix3d truth;
  std::vector<Eigen::Vector2d> src, dst;
  std::vector<char> inlier;
};

Problem make_problem(double outlier_ratio, int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> ux(0, 1279), uy(0, 1023), angle(-0.3, 0.3);
  std::normal_distribution<double> noise(0.0, 0.7);
  Problem p;
  const double a = angle(rng);
  p.truth << std::cos(a), -std::sin(a), 350 + 50 * angle(rng), std::sin(a), std::cos(a), -80, 1e-5, -2e-5, 1;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d s(ux(rng), uy(rng));
    const bool out = i < outlier_ratio * n;
    p.src.push_back(s);
    p.dst.push_back(out ? Eigen::Vector2d(ux(rng), uy(rng))
                        : Eigen::Vector2d(apply_homography(p.truth, s) + Eigen::Vector2d(noise(rng), noise(rng))));
    p.inlier.push_back(!out);
  }
  return p;
}

class RansacOutliers : public ::testing::TestWithParam<double> {};

TEST_P(RansacOutliers, FindsTheModelAndItsInliers) {
  const double ratio = GetParam();
  for (RansacScore score : {RansacScore::kInlierSpread, RansacScore::kInlierCount}) {
    const Problem p = make_problem(ratio, 400, 11);
    HomographyEstimator est(&p.src, &p.dst);
    RansacOptions o;
    o.score = score;
    const auto r = ransac(est, o);
    ASSERT_TRUE(r.success) << ratio;
    EXPECT_LT(testing::homography_rms(r.model, p.truth), 0.25) << ratio;
    int true_pos = 0, false_pos = 0, inliers = 0;
    for (size_t i = 0; i < p.src.size(); ++i) {
      inliers += p.inlier[i];
      if (r.inlier_mask[i]) (p.inlier[i] ? true_pos : false_pos)++;
    }
    EXPECT_GE(true_pos, 0.97 * inliers) << ratio;
    // Only outliers that happen to land within the threshold can be taken (a few at most).
    EXPECT_LE(false_pos, 3) << ratio;
    EXPECT_EQ(r.iterations, 512);
  }
}

INSTANTIATE_TEST_SUITE_P(Ratios, RansacOutliers, ::testing::Values(0.0, 0.3, 0.5, 0.7));

TEST(Ransac, PackedScoreAgreesWithTheExactResiduals) {
  // HomographyEstimator::tally (single precision, vectorised) against squared_error (double), for
  // models near and far from the data's: the same inliers up to the rare residual within float
  // rounding of the threshold, and the same spread sums.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> ux(0, 1279), uy(0, 1023);
  std::normal_distribution<double> noise(0.0, 2.0);
  const Eigen::Matrix3d h = (Eigen::Matrix3d() << 1.01, -0.05, 300, 0.04, 0.99, -80, 1e-5, -2e-5, 1).finished();
  std::vector<Eigen::Vector2d> src, dst;
  for (int i = 0; i < 997; ++i) {  // not a multiple of the vector width
    src.emplace_back(ux(rng), uy(rng));
    dst.push_back(apply_homography(h, src.back()) + Eigen::Vector2d(noise(rng), noise(rng)));
  }
  const HomographyEstimator est(&src, &dst);
  for (int m = 0; m < 20; ++m) {
    Eigen::Matrix3d model = h;
    model(0, 2) += 0.3 * m;
    model(2, 0) += 1e-6 * m;
    const double t2 = 9.0;
    int inliers = 0;
    double sx = 0, sxx = 0;
    for (int i = 0; i < est.num_data(); ++i) {
      if (est.squared_error(model, i) >= t2) continue;
      ++inliers;
      sx += src[i].x();
      sxx += src[i].x() * src[i].x();
    }
    const auto t = est.tally(model, t2);
    EXPECT_NEAR(t.inliers, inliers, 2) << m;
    ASSERT_GT(inliers, 0);
    const double var = sxx / inliers - (sx / inliers) * (sx / inliers);
    const double var_t = t.sxx / t.inliers - (t.sx / t.inliers) * (t.sx / t.inliers);
    EXPECT_NEAR(std::sqrt(var_t), std::sqrt(var), 0.01 * std::sqrt(var)) << m;
  }
}

TEST(Ransac, PureOutliersGiveNoModel) {
  Problem p = make_problem(1.0, 200, 5);
  HomographyEstimator est(&p.src, &p.dst);
  RansacOptions o;
  o.min_inliers = 30;
  EXPECT_FALSE(ransac(est, o).success);
}

TEST(Ransac, BatchIsDeterministicWhateverTheThreadCount) {
  std::vector<Problem> problems;
  for (int k = 0; k < 6; ++k) problems.push_back(make_problem(0.1 * k, 300, 100 + k));
  std::vector<HomographyEstimator> est;
  for (const Problem& p : problems) est.emplace_back(&p.src, &p.dst);
  RansacOptions o;
  const auto serial = ransac_batch(est, o, nullptr);
  ThreadPool pool(3);
  const auto parallel = ransac_batch(est, o, &pool);
  ASSERT_EQ(serial.size(), problems.size());
  for (size_t k = 0; k < problems.size(); ++k) {
    ASSERT_TRUE(serial[k].success);
    EXPECT_EQ(serial[k].inlier_mask, parallel[k].inlier_mask);
    EXPECT_EQ((serial[k].model - parallel[k].model).norm(), 0.0);
    EXPECT_LT(testing::homography_rms(serial[k].model, problems[k].truth), 0.4);
  }
}

TEST(Ransac, TooFewDataGiveNoModel) {
  std::vector<Eigen::Vector2d> s{{0, 0}, {1, 0}, {0, 1}}, d = s;
  HomographyEstimator est(&s, &d);
  EXPECT_FALSE(ransac(est, RansacOptions{}).success);
}

}  // namespace
}  // namespace skystitch
