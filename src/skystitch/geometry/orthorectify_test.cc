#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/orthorectify.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/geometry/rotation.h"

namespace skystitch {
namespace {

TEST(Polygon, ClipAreaAndContainment) {
  const Polygon a = rectangle(0, 0, 10, 10), b = rectangle(5, 5, 20, 20);
  EXPECT_NEAR(polygon_area(a), 100, 1e-12);
  EXPECT_NEAR(polygon_area(clip_convex(a, b)), 25, 1e-9);
  EXPECT_TRUE(clip_convex(a, rectangle(11, 11, 12, 12)).empty());
  Polygon reversed(b.rbegin(), b.rend());
  EXPECT_NEAR(polygon_area(clip_convex(a, reversed)), 25, 1e-9);
  EXPECT_TRUE(convex_contains(a, {5, 5}));
  EXPECT_FALSE(convex_contains(a, {10.5, 5}));
}

struct Cameras {
  Eigen::Matrix3d k;
  CameraPose pi, pj;
};

Cameras two_cameras(const Attitude& ai, const Attitude& aj) {
  Cameras c;
  c.k = intrinsics_from_diagonal_fov(1280, 1024, 62.3).camera_matrix;
  c.pi.position = {0, 0, 20};
  c.pj.position = {6, 2, 20.5};
  c.pi.enu_from_cam = enu_from_camera(ai, default_body_from_camera());
  c.pj.enu_from_cam = enu_from_camera(aj, default_body_from_camera());
  return c;
}

TEST(Orthorectify, RemovesTheAttitude) {
  const Attitude tilted{3.0, -2.0, 30.0};
  const Cameras c = two_cameras(tilted, {});
  // The orthorectified image of a ground point equals what a nadir, north-up camera sees.
  CameraPose nadir = c.pi;
  nadir.enu_from_cam = enu_from_camera({}, default_body_from_camera());
  const Eigen::Matrix3d m = orthorectification(c.k, c.pi.enu_from_cam);
  const Eigen::Vector3d ground(3.0, -1.5, 0.0);
  const Eigen::Vector2d seen = project(c.k, c.pi, ground);
  EXPECT_LT((apply_homography(m, seen) - project(c.k, nadir, ground)).norm(), 1e-6);
}

TEST(Orthorectify, TiltIsSmallForTrueHomographiesAndLargeForWrongOnes) {
  const Cameras c = two_cameras({2.0, -1.5, 10.0}, {-1.0, 2.5, 14.0});
  const Eigen::Matrix3d truth = ground_from_cam(c.k, c.pj).inverse() * ground_from_cam(c.k, c.pi);
  EXPECT_LT(orthorectified_tilt_deg(truth, c.k, c.pi.enu_from_cam, c.k, c.pj.enu_from_cam), 1e-6);
  // Attitudes reported 0.5 degrees off: the tilt says about as much, far below the 5 degree limit.
  const Cameras reported = two_cameras({2.5, -1.5, 10.0}, {-1.0, 2.0, 14.0});
  const double t = orthorectified_tilt_deg(truth, c.k, reported.pi.enu_from_cam, c.k, reported.pj.enu_from_cam);
  EXPECT_GT(t, 0.2);
  EXPECT_LT(t, 1.5);
  // A homography with a strong projective part (a wrong match) is far above it.
  Eigen::Matrix3d wrong = truth;
  wrong(2, 0) += 4e-4;
  wrong(2, 1) -= 3e-4;
  EXPECT_GT(orthorectified_tilt_deg(wrong, c.k, c.pi.enu_from_cam, c.k, c.pj.enu_from_cam), 10.0);
  // A mirror image is never a view from above.
  Eigen::Matrix3d mirror = truth * Eigen::Vector3d(-1, 1, 1).asDiagonal();
  EXPECT_EQ(orthorectified_tilt_deg(mirror, c.k, c.pi.enu_from_cam, c.k, c.pj.enu_from_cam), 90.0);
}

}  // namespace
}  // namespace skystitch
