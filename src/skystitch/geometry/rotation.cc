#include "skystitch/geometry/rotation.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <Eigen/Geometry>

#include "skystitch/util/units.h"

namespace skystitch {

Eigen::Matrix3d ned_from_body(const Attitude& a) {
  return (Eigen::AngleAxisd(a.yaw_deg * kDegToRad, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(a.pitch_deg * kDegToRad, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(a.roll_deg * kDegToRad, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Attitude attitude_from_rotation(const Eigen::Matrix3d& r) {
  // r = Rz(y) Ry(p) Rx(r): r20 = -sin p, r21 = cos p sin r, r22 = cos p cos r,
  // r10 = sin y cos p, r00 = cos y cos p.
  Attitude a;
  a.pitch_deg = std::asin(std::clamp(-r(2, 0), -1.0, 1.0)) * kRadToDeg;
  a.roll_deg = std::atan2(r(2, 1), r(2, 2)) * kRadToDeg;
  a.yaw_deg = std::atan2(r(1, 0), r(0, 0)) * kRadToDeg;
  return a;
}

Eigen::Matrix3d enu_from_ned() {
  Eigen::Matrix3d m;
  m << 0, 1, 0,  //
      1, 0, 0,   //
      0, 0, -1;
  return m;
}

Eigen::Matrix3d default_body_from_camera() {
  // Columns are the camera axes in body coordinates: x_cam = +y_body (right wing),
  // y_cam = -x_body (toward the tail), z_cam = +z_body (down).
  Eigen::Matrix3d m;
  m << 0, -1, 0,  //
      1, 0, 0,    //
      0, 0, 1;
  return m;
}

Eigen::Matrix3d pointing_from_camera() {
  // Columns are the camera axes in pointing coordinates.
  Eigen::Matrix3d m;
  m << 0, 0, 1,  //
      1, 0, 0,   //
      0, 1, 0;
  return m;
}

Eigen::Matrix3d enu_from_camera(const Attitude& attitude, const Eigen::Matrix3d& body_from_camera) {
  return enu_from_ned() * ned_from_body(attitude) * body_from_camera;
}

double wrap_degrees_360(double angle_deg) {
  const double a = std::fmod(angle_deg, 360.0);
  return a < 0.0 ? a + 360.0 : a;
}

double interpolate_degrees(double a_deg, double b_deg, double f) { return a_deg + f * wrap_degrees(b_deg - a_deg); }

double wrap_degrees(double angle_deg) {
  double a = std::fmod(angle_deg, 360.0);
  if (a <= -180.0) a += 360.0;
  if (a > 180.0) a -= 360.0;
  return a;
}

}  // namespace skystitch
