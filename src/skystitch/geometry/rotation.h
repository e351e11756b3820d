// Rotations between the world (ENU), NED, body and camera frames. Conventions: conventions.h.
#pragma once

#include <Eigen/Core>

namespace skystitch {

// Attitude of the body frame in NED as ZYX Euler angles, degrees (MAVLink ATTITUDE convention).
struct Attitude {
  double roll_deg = 0.0;   // positive: right wing down
  double pitch_deg = 0.0;  // positive: nose up
  double yaw_deg = 0.0;    // 0: nose north, positive clockwise seen from above
};

// ned_from_body = Rz(yaw) * Ry(pitch) * Rx(roll).
Eigen::Matrix3d ned_from_body(const Attitude& attitude);
// The inverse of ned_from_body for a proper rotation; pitch in [-90, 90], roll and yaw in (-180, 180].
Attitude attitude_from_rotation(const Eigen::Matrix3d& ned_from_body);

// Swaps north/east and flips down to up; its own inverse.
Eigen::Matrix3d enu_from_ned();

// The default camera mounting: looking straight down with the image top toward the nose, so that the
// image's x axis is the right wing and its y axis points to the tail.
Eigen::Matrix3d default_body_from_camera();

// The camera of a pointing frame: a frame with x along the line of sight, y right and z down (a
// gimbal's, or a sensor's line of sight), turned in NED by ZYX Euler angles like the body
// (Attitude: yaw = azimuth from north, pitch = elevation, -90 straight down, roll about the line of
// sight). Camera z = pointing x, camera x = pointing y, camera y = pointing z: the image top up at
// zero roll.
Eigen::Matrix3d pointing_from_camera();

// enu_from_cam = enu_from_ned * ned_from_body(attitude) * body_from_camera.
Eigen::Matrix3d enu_from_camera(const Attitude& attitude, const Eigen::Matrix3d& body_from_camera);

// Wraps an angle in degrees into (-180, 180].
double wrap_degrees(double angle_deg);
// Wraps an angle in degrees into [0, 360) (headings).
double wrap_degrees_360(double angle_deg);
// The angle a fraction `f` of the way from `a` to `b`, the short way round (not wrapped).
double interpolate_degrees(double a_deg, double b_deg, double f);

}  // namespace skystitch
