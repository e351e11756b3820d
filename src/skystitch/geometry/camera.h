// The pinhole camera and the homographies between its image and the ground plane.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace skystitch {

// Intrinsics of a camera; pixel coordinates as in conventions.h.
struct CameraIntrinsics {
  int width = 0;
  int height = 0;
  Eigen::Matrix3d camera_matrix = Eigen::Matrix3d::Identity();  // K: pixel_from_cam (normalised)
  std::vector<double> distortion;  // OpenCV order k1 k2 p1 p2 [k3 ...]; empty or zeros: none

  bool check() const;
  bool has_distortion() const;
};

// An ideal centred camera (square pixels, no skew, no distortion) whose image diagonal spans
// `diagonal_fov_deg`: f = (diagonal / 2) / tan(fov / 2), principal point at the image centre.
CameraIntrinsics intrinsics_from_diagonal_fov(int width, int height, double diagonal_fov_deg);

// An ideal centred camera whose image width spans `hfov_deg` and height `vfov_deg` (the fields of
// view MISB metadata gives, from the outer edge of the first pixel to that of the last):
// fx = (width / 2) / tan(hfov / 2), fy likewise, the principal point at the image centre.
CameraIntrinsics intrinsics_from_fov(int width, int height, double hfov_deg, double vfov_deg);

// The vertical field of view of square pixels whose `width` spans `hfov_deg`.
double vertical_fov_deg(int width, int height, double hfov_deg);

// Where a camera is and how it is turned, in world (ENU) coordinates.
struct CameraPose {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();          // camera centre, ENU metres
  Eigen::Matrix3d enu_from_cam = Eigen::Matrix3d::Identity();  // rotation, see rotation.h
};

// Pixel of an ENU point seen by an undistorted camera (behind-the-camera points give nonsense; the
// caller checks depth with depth_of()).
Eigen::Vector2d project(const Eigen::Matrix3d& camera_matrix, const CameraPose& pose,
                        const Eigen::Vector3d& point_enu);
double depth_of(const CameraPose& pose, const Eigen::Vector3d& point_enu);

// The homography that maps ground-plane points (E, N) (z = 0) to pixels:
// cam_from_ground = K * [r1 r2 t] with cam_from_enu = [R | t].
Eigen::Matrix3d cam_from_ground(const Eigen::Matrix3d& camera_matrix, const CameraPose& pose);
// Its inverse, normalised so that h(2,2) = 1: pixels to ground (E, N) metres.
Eigen::Matrix3d ground_from_cam(const Eigen::Matrix3d& camera_matrix, const CameraPose& pose);
// The inverse of ground_from_cam(): the pose whose ground_from_cam is (closest to) `ground_from_cam`
// (any scale). The rotation is the nearest orthonormal one to the homography's [r1 r2 r1xr2]; exact
// homographies give the pose back exactly (of the two mirror poses a plane homography allows, the
// one above the ground). False when the homography is degenerate.
bool pose_from_ground_homography(const Eigen::Matrix3d& camera_matrix, const Eigen::Matrix3d& ground_from_cam,
                                 CameraPose* pose);

}  // namespace skystitch
