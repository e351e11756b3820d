#include <gtest/gtest.h>

#include <Eigen/Dense>

#include <random>

#include "skystitch/estimate/homography_solver.h"
#include "skystitch/estimate/testing.h"
#include "skystitch/geometry/homography.h"

namespace skystitch {
namespace {

Eigen::Matrix3d test_homography() {
  Eigen::Matrix3d h;
  h << 0.98, -0.17, 412.0, 0.16, 1.03, -95.0, 2.1e-5, -3.4e-5, 1.0;
  return h;
}

TEST(Homography4pt, RecoversAnExactHomography) {
  const Eigen::Matrix3d h = test_homography();
  std::array<Eigen::Vector2d, 4> s{Eigen::Vector2d(10, 20), Eigen::Vector2d(1200, 40), Eigen::Vector2d(1150, 990),
                                   Eigen::Vector2d(30, 1000)};
  std::array<Eigen::Vector2d, 4> d;
  for (int k = 0; k < 4; ++k) d[k] = apply_homography(h, s[k]);
  Eigen::Matrix3d est;
  ASSERT_TRUE(solve_homography_4pt(s, d, &est));
  EXPECT_LT(testing::homography_rms(est, h), 1e-7);
}

TEST(Homography4pt, ExactForAnyOrderOfFourPointsInGeneralPosition) {
  // RANSAC draws samples in any order: convex, crossed and non-convex quadrilaterals alike.
  const Eigen::Matrix3d h = test_homography();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> ux(0, 1279), uy(0, 1023);
  int solved = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    std::array<Eigen::Vector2d, 4> s, d;
    for (int k = 0; k < 4; ++k) {
      s[k] = Eigen::Vector2d(ux(rng), uy(rng));
      d[k] = apply_homography(h, s[k]);
    }
    Eigen::Matrix3d est;
    if (!solve_homography_4pt(s, d, &est)) continue;  // nearly collinear draws
    ++solved;
    for (int k = 0; k < 4; ++k) EXPECT_LT((apply_homography(est, s[k]) - d[k]).norm(), 1e-6) << trial;
    EXPECT_LT(testing::homography_rms(est, h), 1e-5) << trial;
  }
  EXPECT_GT(solved, 1950);
}

TEST(Homography4pt, RefusesDegenerateSamples) {
  std::array<Eigen::Vector2d, 4> collinear{Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 1), Eigen::Vector2d(2, 2),
                                           Eigen::Vector2d(50, 3)};
  std::array<Eigen::Vector2d, 4> d = collinear;
  Eigen::Matrix3d est;
  EXPECT_FALSE(solve_homography_4pt(collinear, d, &est));
  std::array<Eigen::Vector2d, 4> same{Eigen::Vector2d(5, 5), Eigen::Vector2d(5, 5), Eigen::Vector2d(5, 5),
                                      Eigen::Vector2d(5, 5)};
  EXPECT_FALSE(solve_homography_4pt(same, same, &est));
}

TEST(HomographyLeastSquares, AveragesNoiseDownAndGaussNewtonHelps) {
  const Eigen::Matrix3d h = test_homography();
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> ux(0, 1279), uy(0, 1023);
  std::normal_distribution<double> noise(0.0, 0.5);
  std::vector<Eigen::Vector2d> s, d;
  for (int i = 0; i < 300; ++i) {
    s.emplace_back(ux(rng), uy(rng));
    d.push_back(apply_homography(h, s.back()) + Eigen::Vector2d(noise(rng), noise(rng)));
  }
  auto dlt = solve_homography_least_squares(s, d, 0);
  auto gn = solve_homography_least_squares(s, d, 5);
  ASSERT_TRUE(dlt && gn);
  // 300 points at 0.5 px noise: the fit error is a small fraction of the noise.
  EXPECT_LT(testing::homography_rms(*gn, h), 0.12);
  EXPECT_LE(testing::homography_rms(*gn, h), testing::homography_rms(*dlt, h) + 1e-3);
}

TEST(HomographyLeastSquares, RefusesTooFewOrCollinearPoints) {
  std::vector<Eigen::Vector2d> s{{0, 0}, {1, 0}, {2, 0}}, d = s;
  EXPECT_FALSE(solve_homography_least_squares(s, d));
  std::vector<Eigen::Vector2d> line;
  for (int i = 0; i < 20; ++i) line.emplace_back(i, 2 * i + 1);
  EXPECT_FALSE(solve_homography_least_squares(line, line));
}

}  // namespace
}  // namespace skystitch
