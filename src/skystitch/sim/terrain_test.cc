#include "skystitch/sim/terrain.h"

#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "skystitch/sim/renderer.h"
#include "skystitch/sim/testing.h"
#include "skystitch/util/units.h"

namespace skystitch {
namespace {

// Rays from 20 m down at up to 35 degrees off nadir meet the surface on it, and no point of the ray
// before the hit lies below the surface (the first intersection, also behind a terrace's wall).
TEST(Terrain, RaysMeetTheSurfaceAtTheirFirstIntersection) {
  for (const ReliefShape shape : {ReliefShape::kHills, ReliefShape::kSteps}) {
    const Terrain t({shape, 3.0, 12.0}, 7);
    EXPECT_GT(t.max_slope(), 0.1);
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> pos(-50.0, 50.0), angle(-35.0, 35.0);
    for (int k = 0; k < 400; ++k) {
      const Eigen::Vector3d origin(pos(rng), pos(rng), 20.0);
      const double ax = angle(rng) * kDegToRad, ay = angle(rng) * kDegToRad;
      const Eigen::Vector3d dir = Eigen::Vector3d(std::tan(ax), std::tan(ay), -1.0).normalized();
      const auto hit = t.intersect(origin, dir);
      ASSERT_TRUE(hit.has_value());
      EXPECT_NEAR(hit->z(), t.height(hit->x(), hit->y()), 2e-3) << enum_name(kReliefShapeNames, shape);
      const double length = (*hit - origin).norm();
      for (int i = 1; i < 2000; ++i) {
        const Eigen::Vector3d p = origin + dir * (length * i / 2000.0);
        ASSERT_GT(p.z(), t.height(p.x(), p.y()) - 2e-3) << "passed through the surface";
      }
    }
  }
  EXPECT_TRUE(Terrain().flat());
  EXPECT_FALSE(Terrain().intersect({0, 0, 10}, {0, 0, 1}).has_value());
}

TEST(Terrain, JsonRoundTripGivesTheSameHeights) {
  for (const ReliefShape shape : {ReliefShape::kFlat, ReliefShape::kHills, ReliefShape::kSteps}) {
    const Terrain t({shape, 2.5, 20.0}, 11);
    auto back = Terrain::from_json(nlohmann::json::parse(t.to_json().dump()));
    ASSERT_TRUE(back.ok()) << back.status().message();
    for (const auto& [e, n] : {std::pair{0.0, 0.0}, std::pair{13.7, -4.1}, std::pair{-250.0, 77.0}})
      EXPECT_DOUBLE_EQ(back->height(e, n), t.height(e, n));
    if (shape != ReliefShape::kFlat) {
      EXPECT_NEAR(t.max_height(), 1.25, 1e-12);
      EXPECT_NEAR(t.min_height(), -1.25, 1e-12);
    }
  }
  EXPECT_FALSE(Terrain::from_json({{"shape", "craters"}}).ok());
  EXPECT_FALSE(Terrain::from_json({{"shape", "hills"}, {"height_m", 2.0}}).ok());
}

// Over hills, a calm camera's pixel shows the texture where its ray meets the relief, not where it
// would meet the flat plane: rendered pixels against the texture sampled at both points.
TEST(Terrain, RenderedPixelsShowTheGroundWhereTheirRaysMeetTheRelief) {
  SimulatorOptions o = skystitch::testing::one_uav_options(320, 256, true);
  o.camera.supersample = 1;
  o.ground.relief = {ReliefShape::kHills, 4.0, 10.0};
  o.formation.altitude_m = 12.0;
  auto ground = GroundTexture::load(o.ground);
  ASSERT_TRUE(ground.ok());
  const Scenario s(o);
  const UavFrame f = s.sample(0, 0);
  const cv::Mat rendered = render_frame(s, *ground, {}, 0, f).bgr;
  cv::Mat smooth_texture;
  cv::GaussianBlur(ground->bgr(), smooth_texture, {0, 0}, 1.5);
  const Eigen::Matrix3d ray_from_img = f.pose.enu_from_cam * s.intrinsics().camera_matrix.inverse();
  double relief_error = 0.0, flat_error = 0.0;
  int n = 0;
  for (int y = 20; y < 236; y += 12) {
    for (int x = 20; x < 300; x += 12) {
      const Eigen::Vector3d dir = ray_from_img * Eigen::Vector3d(x, y, 1);
      const auto hit = s.terrain().intersect(f.pose.position, dir);
      ASSERT_TRUE(hit.has_value());
      const Eigen::Vector3d on_relief = ground->tex_from_ground() * Eigen::Vector3d(hit->x(), hit->y(), 1);
      const Eigen::Vector3d flat_ground = f.ground_from_cam * Eigen::Vector3d(x, y, 1);
      const Eigen::Vector3d on_flat = ground->tex_from_ground() * (flat_ground / flat_ground.z());
      const auto texel = [&](const Eigen::Vector3d& p) {
        return cv::Vec3d(smooth_texture.at<cv::Vec3b>(static_cast<int>(std::lround(p.y())),
                                                      static_cast<int>(std::lround(p.x()))));
      };
      const cv::Vec3d seen(rendered.at<cv::Vec3b>(y, x));
      relief_error += cv::norm(seen - texel(on_relief));
      flat_error += cv::norm(seen - texel(on_flat));
      ++n;
    }
  }
  relief_error /= n;
  flat_error /= n;
  EXPECT_LT(relief_error, 0.5 * flat_error) << relief_error << " vs " << flat_error;
  EXPECT_LT(relief_error, 25.0);
}

// A level lidar reads the distance to the surface under it (the first echo within its 2 degree cone);
// beyond its range, nothing.
TEST(Terrain, TheRangefinderReadsTheDistanceToTheSurfaceBelow) {
  SimulatorOptions o = skystitch::testing::one_uav_options(320, 256, true);
  o.ground.relief = {ReliefShape::kHills, 3.0, 15.0};
  o.rangefinder.kind = RangefinderKind::kLidar;
  o.rangefinder.noise_m = 0.0;
  const Scenario s(o);
  double worst = 0.0;
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector3d p(k * 1.7 - 40.0, k * 0.9 - 20.0, 20.0);
    const double r = s.range_reading(p, {0, 0, 0}, 1);
    worst = std::max(worst, std::abs(r - (20.0 - s.terrain().height(p.x(), p.y()))));
    EXPECT_LE(r, 20.0 - s.terrain().height(p.x(), p.y()) + 1e-3);  // the first echo is never farther
  }
  // The first echo comes from within the cone's footprint (radius 20 m x tan 1 degree), where the
  // surface rises at most max_slope per metre.
  EXPECT_LT(worst, s.terrain().max_slope() * 20.0 * std::tan(1.0 * kDegToRad) + 1e-3);
  EXPECT_GT(worst, 0.01);
  EXPECT_TRUE(std::isnan(s.range_reading({0, 0, 60.0}, {0, 0, 0}, 1)));  // 60 m: beyond the lidar's 40 m
  o.rangefinder.kind = RangefinderKind::kUltrasonic;
  const Scenario wide(o);
  EXPECT_TRUE(std::isnan(wide.range_reading({0, 0, 20.0}, {0, 0, 0}, 1)));  // 7 m range
  // A 30 degree cone over hills hears the nearest crest, not the point below.
  double nearer = 0.0;
  for (int k = 0; k < 50; ++k) {
    const Eigen::Vector3d p(k * 1.7 - 40.0, k * 0.9 - 20.0, 6.0);
    nearer += (6.0 - wide.terrain().height(p.x(), p.y())) - wide.range_reading(p, {0, 0, 0}, 1);
  }
  EXPECT_GT(nearer / 50, 0.02);
}

}  // namespace
}  // namespace skystitch
