#include "skystitch/geometry/rotation.h"

#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <gtest/gtest.h>

namespace skystitch {
namespace {

constexpr double kTol = 1e-12;

Eigen::Vector3d nose_in_ned(const Attitude& a) { return ned_from_body(a) * Eigen::Vector3d::UnitX(); }
Eigen::Vector3d right_wing_in_ned(const Attitude& a) { return ned_from_body(a) * Eigen::Vector3d::UnitY(); }

TEST(Rotation, YawTurnsTheNoseClockwiseFromNorth) {
  EXPECT_LT((nose_in_ned({0, 0, 0}) - Eigen::Vector3d(1, 0, 0)).norm(), kTol);   // north
  EXPECT_LT((nose_in_ned({0, 0, 90}) - Eigen::Vector3d(0, 1, 0)).norm(), kTol);  // east
  EXPECT_LT((nose_in_ned({0, 0, -90}) - Eigen::Vector3d(0, -1, 0)).norm(), kTol);  // west
  const double s = std::sqrt(0.5);
  EXPECT_LT((nose_in_ned({0, 0, 45}) - Eigen::Vector3d(s, s, 0)).norm(), kTol);  // north-east
}

TEST(Rotation, PitchLiftsTheNoseAndRollDropsTheRightWing) {
  const double c10 = std::cos(10.0 * M_PI / 180.0), s10 = std::sin(10.0 * M_PI / 180.0);
  // Nose up 10 degrees: forward and up, and up is negative down.
  EXPECT_LT((nose_in_ned({0, 10, 0}) - Eigen::Vector3d(c10, 0, -s10)).norm(), kTol);
  // Roll 30 degrees right: the right wing points east and down.
  EXPECT_LT((right_wing_in_ned({30, 0, 0}) - Eigen::Vector3d(0, std::cos(M_PI / 6), 0.5)).norm(), kTol);
}

TEST(Rotation, ZyxOrderHandComputed) {
  // Yaw 90 then pitch 30: the nose points east and 30 degrees up.
  const double c30 = std::cos(M_PI / 6);
  EXPECT_LT((nose_in_ned({0, 30, 90}) - Eigen::Vector3d(0, c30, -0.5)).norm(), kTol);
  // Yaw 90, roll 90: the right wing of an east-facing aircraft rolled on its side points down.
  EXPECT_LT((right_wing_in_ned({90, 0, 90}) - Eigen::Vector3d(0, 0, 1)).norm(), kTol);
  // Yaw 90, pitch 30, roll 90: right wing = Rz(90) Ry(30) Rx(90) e_y = Rz(90) Ry(30) e_z
  // = Rz(90) (sin30, 0, cos30) = (0, sin30, cos30).
  EXPECT_LT((right_wing_in_ned({90, 30, 90}) - Eigen::Vector3d(0, 0.5, c30)).norm(), kTol);
}

TEST(Rotation, EulerRoundTrip) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> roll(-179.0, 179.0), pitch(-89.0, 89.0), yaw(-179.0, 179.0);
  for (int i = 0; i < 500; ++i) {
    const Attitude a{roll(rng), pitch(rng), yaw(rng)};
    const Attitude b = attitude_from_rotation(ned_from_body(a));
    EXPECT_NEAR(b.roll_deg, a.roll_deg, 1e-9);
    EXPECT_NEAR(b.pitch_deg, a.pitch_deg, 1e-9);
    EXPECT_NEAR(b.yaw_deg, a.yaw_deg, 1e-9);
  }
}

TEST(Rotation, DefaultCameraLooksDownWithImageTopTowardTheNose) {
  const Eigen::Matrix3d b = default_body_from_camera();
  EXPECT_NEAR(b.determinant(), 1.0, kTol);
  // Level, nose north: optical axis down, image x east, image y (downwards in the image) south.
  const Eigen::Matrix3d r = enu_from_camera({0, 0, 0}, b);
  EXPECT_LT((r * Eigen::Vector3d::UnitZ() - Eigen::Vector3d(0, 0, -1)).norm(), kTol);
  EXPECT_LT((r * Eigen::Vector3d::UnitX() - Eigen::Vector3d(1, 0, 0)).norm(), kTol);
  EXPECT_LT((r * Eigen::Vector3d::UnitY() - Eigen::Vector3d(0, -1, 0)).norm(), kTol);
  // Nose east: image top (-y) points east.
  const Eigen::Matrix3d east = enu_from_camera({0, 0, 90}, b);
  EXPECT_LT((east * -Eigen::Vector3d::UnitY() - Eigen::Vector3d(1, 0, 0)).norm(), kTol);
  // Pitch up 10: the belly, and the camera on it, turns forward: the optical axis tilts toward the
  // north for a north-facing aircraft, and the image centre sees ground ahead of the aircraft.
  const Eigen::Vector3d axis = enu_from_camera({0, 10, 0}, b) * Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(axis.y(), std::sin(10 * M_PI / 180), kTol);
  EXPECT_NEAR(axis.z(), -std::cos(10 * M_PI / 180), kTol);
}

TEST(Rotation, WrapDegrees) {
  EXPECT_DOUBLE_EQ(wrap_degrees(190.0), -170.0);
  EXPECT_DOUBLE_EQ(wrap_degrees(-180.0), 180.0);
  EXPECT_DOUBLE_EQ(wrap_degrees(720.5), 0.5);
  EXPECT_DOUBLE_EQ(wrap_degrees(-45.0), -45.0);
}

}  // namespace
}  // namespace skystitch

namespace skystitch {
namespace {

TEST(Rotation, HeadingsWrapAndInterpolateTheShortWay) {
  EXPECT_DOUBLE_EQ(wrap_degrees_360(-30.0), 330.0);
  EXPECT_DOUBLE_EQ(wrap_degrees_360(725.0), 5.0);
  EXPECT_DOUBLE_EQ(wrap_degrees_360(0.0), 0.0);
  EXPECT_DOUBLE_EQ(wrap_degrees_360(interpolate_degrees(350.0, 10.0, 0.25)), 355.0);
  EXPECT_DOUBLE_EQ(interpolate_degrees(10.0, 350.0, 0.5), 0.0);
  EXPECT_DOUBLE_EQ(interpolate_degrees(-170.0, 170.0, 0.5), -180.0);
}

}  // namespace
}  // namespace skystitch
