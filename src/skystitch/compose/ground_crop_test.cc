#include "skystitch/compose/ground_crop.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"

namespace skystitch {
namespace {

constexpr double kPi = 3.14159265358979323846;

// A 640 x 480 camera (60 deg across) 50 m up, looking north `below_deg` under the horizon, its image
// x axis east and y axis down the image; rolled by `roll_deg` about its optical axis.
Eigen::Matrix3d pano_from_cam(double below_deg, double roll_deg, CameraIntrinsics* k) {
  *k = intrinsics_from_fov(640, 480, 60.0, 46.8);
  const double t = below_deg * kPi / 180;
  const Eigen::Vector3d z(0, std::cos(t), -std::sin(t)), x0(1, 0, 0);
  const Eigen::Vector3d y0 = z.cross(x0);
  const double r = roll_deg * kPi / 180;
  const Eigen::Vector3d x = std::cos(r) * x0 + std::sin(r) * y0, y = z.cross(x);
  CameraPose pose;
  pose.position = Eigen::Vector3d(0, 0, 50);
  pose.enu_from_cam.col(0) = x;
  pose.enu_from_cam.col(1) = y;
  pose.enu_from_cam.col(2) = z;
  return ground_from_cam(k->camera_matrix, pose);
}

// The linear panorama size of image pixel (u, v) under g, and whether it sees the ground (its ray
// points the same way as the frame's bottom centre, which always does here).
double stretch(const Eigen::Matrix3d& g, double u, double v) {
  return std::sqrt(std::abs(homography_jacobian(g, {u, v}).determinant()));
}
bool ground(const Eigen::Matrix3d& g, double u, double v) {
  return (g * Eigen::Vector3d(u, v, 1)).z() * (g * Eigen::Vector3d(319.5, 479, 1)).z() > 0;
}

// Every kept pixel sees ground stretched at most `max` times the frame's least stretched pixel,
// and the band is tight: the row or column just outside it breaks that.
void expect_tight(const Eigen::Matrix3d& g, const GroundCrop& c, double max) {
  double least = 1e300;
  for (double u : {0.0, 319.5, 639.0})
    for (double v : {0.0, 239.5, 479.0})
      if (ground(g, u, v)) least = std::min(least, stretch(g, u, v));
  for (int u : {c.rect.x, c.rect.x + c.rect.width - 1})
    for (int v : {c.rect.y, c.rect.y + c.rect.height - 1}) {
      ASSERT_TRUE(ground(g, u, v)) << u << "," << v << " is above the horizon";
      EXPECT_LE(stretch(g, u, v), max * least * 1.001) << u << "," << v;
    }
  double outside = 0;
  if (c.rect.y > 0) outside = std::max({outside, stretch(g, 0, c.rect.y - 1), stretch(g, 639, c.rect.y - 1)});
  if (c.rect.y + c.rect.height < 480)
    outside = std::max(
        {outside, stretch(g, 0, c.rect.y + c.rect.height), stretch(g, 639, c.rect.y + c.rect.height)});
  if (c.rect.x > 0) outside = std::max({outside, stretch(g, c.rect.x - 1, 0), stretch(g, c.rect.x - 1, 479)});
  if (c.rect.x + c.rect.width < 640)
    outside =
        std::max({outside, stretch(g, c.rect.x + c.rect.width, 0), stretch(g, c.rect.x + c.rect.width, 479)});
  EXPECT_GT(outside, max * least * 0.97);
}

TEST(GroundCrop, ANadirFrameIsKeptWhole) {
  CameraIntrinsics k;
  const GroundCrop c = ground_crop(pano_from_cam(90.0, 0.0, &k), 640, 480, 8.0);
  EXPECT_FALSE(c.cut);
  EXPECT_FALSE(c.empty);
  EXPECT_EQ(c.rect, cv::Rect(0, 0, 640, 480));
  // 30 deg oblique: 6.6 to 53.4 deg below the horizon; the top rows are stretched 20x and go.
  const Eigen::Matrix3d g = pano_from_cam(30.0, 0.0, &k);
  const GroundCrop o = ground_crop(g, 640, 480, 8.0);
  EXPECT_TRUE(o.cut);
  EXPECT_EQ(o.rect.y + o.rect.height, 480);
  EXPECT_GT(o.rect.y, 0);
  expect_tight(g, o, 8.0);
}

// 10 deg under the horizon: the horizon is 13.4 deg above the centre, inside the frame; the sky and
// the far, stretched ground are cut, also with the frame rolled (the band then runs along the side
// that faces away from the sky).
TEST(GroundCrop, TheSkyAndTheFarDistanceAreCut) {
  for (double roll : {0.0, 20.0, 90.0}) {
    CameraIntrinsics k;
    const Eigen::Matrix3d g = pano_from_cam(10.0, roll, &k);
    const GroundCrop c = ground_crop(g, 640, 480, 8.0);
    ASSERT_TRUE(c.cut) << roll;
    ASSERT_FALSE(c.empty) << roll;
    expect_tight(g, c, 8.0);
    EXPECT_GT(c.rect.area(), 640 * 480 / 20) << roll;
  }
}

}  // namespace
}  // namespace skystitch
