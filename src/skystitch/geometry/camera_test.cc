#include "skystitch/geometry/camera.h"

#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/rotation.h"

namespace skystitch {
namespace {

TEST(Camera, IntrinsicsFromDiagonalFovOfThePaperCamera) {
  const CameraIntrinsics c = intrinsics_from_diagonal_fov(1280, 1024, 62.3);
  // diagonal 1639.2 px, f = 819.6 / tan(31.15 deg) = 1356.0 px
  EXPECT_NEAR(c.camera_matrix(0, 0), 1356.0, 0.5);
  EXPECT_DOUBLE_EQ(c.camera_matrix(0, 0), c.camera_matrix(1, 1));
  EXPECT_DOUBLE_EQ(c.camera_matrix(0, 2), 639.5);
  EXPECT_DOUBLE_EQ(c.camera_matrix(1, 2), 511.5);
  EXPECT_TRUE(c.check());
  EXPECT_FALSE(c.has_distortion());
}

TEST(Camera, GroundFromCamHandComputedNadirCase) {
  const CameraIntrinsics c = intrinsics_from_diagonal_fov(1280, 1024, 62.3);
  const double f = c.camera_matrix(0, 0);
  CameraPose pose;
  pose.position = {10.0, 20.0, 20.0};
  pose.enu_from_cam = enu_from_camera({0, 0, 0}, default_body_from_camera());
  const Eigen::Matrix3d g = ground_from_cam(c.camera_matrix, pose);
  // The principal point is straight below the camera.
  EXPECT_LT((apply_homography(g, {639.5, 511.5}) - Eigen::Vector2d(10, 20)).norm(), 1e-9);
  // f pixels to the right is 45 degrees off nadir: 20 m east at 20 m altitude.
  EXPECT_LT((apply_homography(g, {639.5 + f, 511.5}) - Eigen::Vector2d(30, 20)).norm(), 1e-9);
  // f/2 pixels up in the image (toward the nose, north) is 10 m north.
  EXPECT_LT((apply_homography(g, {639.5, 511.5 - f / 2}) - Eigen::Vector2d(10, 30)).norm(), 1e-9);
  EXPECT_DOUBLE_EQ(g(2, 2), 1.0);
}

TEST(Camera, GroundFromCamAgreesWithProjectingKnownGroundPoints) {
  const CameraIntrinsics c = intrinsics_from_diagonal_fov(1280, 1024, 62.3);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> tilt(-6.0, 6.0), yaw(-180.0, 180.0), xy(-30.0, 30.0),
      alt(10.0, 60.0), px(0.0, 1279.0), py(0.0, 1023.0);
  for (int trial = 0; trial < 200; ++trial) {
    CameraPose pose;
    pose.position = {xy(rng), xy(rng), alt(rng)};
    pose.enu_from_cam = enu_from_camera({tilt(rng), tilt(rng), yaw(rng)}, default_body_from_camera());
    const Eigen::Matrix3d g = ground_from_cam(c.camera_matrix, pose);
    const Eigen::Matrix3d cg = cam_from_ground(c.camera_matrix, pose);
    for (int k = 0; k < 20; ++k) {
      // A pixel, its ray intersected with the ground by hand, then projected back.
      const Eigen::Vector2d pixel(px(rng), py(rng));
      const Eigen::Vector3d ray = pose.enu_from_cam * c.camera_matrix.inverse() * pixel.homogeneous();
      ASSERT_LT(ray.z(), 0.0);
      const Eigen::Vector3d ground = pose.position + ray * (-pose.position.z() / ray.z());
      EXPECT_NEAR(ground.z(), 0.0, 1e-9);
      const Eigen::Vector2d mapped = apply_homography(g, pixel);
      EXPECT_LT((mapped - ground.head<2>()).norm(), 1e-7);
      EXPECT_GT(depth_of(pose, ground), 0.0);
      EXPECT_LT((project(c.camera_matrix, pose, ground) - pixel).norm(), 1e-7);
      EXPECT_LT((apply_homography(cg, ground.head<2>()) - pixel).norm(), 1e-7);
    }
  }
}

TEST(Camera, PoseFromGroundHomographyInvertsGroundFromCam) {
  const CameraIntrinsics c = intrinsics_from_diagonal_fov(1280, 1024, 62.3);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> tilt(-8, 8), yaw(-180, 180), pos(-50, 50), alt(10, 80);
  for (int k = 0; k < 50; ++k) {
    CameraPose pose;
    pose.position = {pos(rng), pos(rng), alt(rng)};
    pose.enu_from_cam = enu_from_camera({tilt(rng), tilt(rng), yaw(rng)}, default_body_from_camera());
    // Any scale of the homography, even a negative one, gives the same pose.
    const Eigen::Matrix3d g = ground_from_cam(c.camera_matrix, pose) * (k % 2 ? -3.7 : 0.25);
    CameraPose back;
    ASSERT_TRUE(pose_from_ground_homography(c.camera_matrix, g, &back));
    EXPECT_LT((back.position - pose.position).norm(), 1e-8);
    EXPECT_LT((back.enu_from_cam - pose.enu_from_cam).norm(), 1e-10);
  }
  // A singular homography is refused.
  CameraPose out;
  EXPECT_FALSE(pose_from_ground_homography(c.camera_matrix, Eigen::Matrix3d::Zero(), &out));
}

TEST(Homography, JacobianMatchesFiniteDifferences) {
  Eigen::Matrix3d h;
  h << 1.1, 0.05, 3.0, -0.02, 0.95, -7.0, 1e-4, -2e-4, 1.0;
  const Eigen::Vector2d p(120.0, 340.0);
  const Eigen::Matrix2d j = homography_jacobian(h, p);
  const double eps = 1e-4;
  for (int axis = 0; axis < 2; ++axis) {
    Eigen::Vector2d d = Eigen::Vector2d::Zero();
    d[axis] = eps;
    const Eigen::Vector2d numeric = (apply_homography(h, p + d) - apply_homography(h, p - d)) / (2 * eps);
    EXPECT_LT((numeric - j.col(axis)).norm(), 1e-8);
  }
  EXPECT_DOUBLE_EQ(normalize_homography(h * 3.0)(2, 2), 1.0);
  EXPECT_LT((normalize_homography(h * -2.0) - h).norm(), 1e-12);
}

}  // namespace
}  // namespace skystitch
