#include "skystitch/geometry/camera.h"

#include <cmath>
#include <numbers>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include "skystitch/geometry/homography.h"

namespace skystitch {

bool CameraIntrinsics::check() const {
  if (width <= 0 || height <= 0) return false;
  if (!camera_matrix.allFinite()) return false;
  if (camera_matrix(0, 0) <= 0 || camera_matrix(1, 1) <= 0) return false;
  if (camera_matrix(2, 0) != 0 || camera_matrix(2, 1) != 0 || camera_matrix(2, 2) != 1) return false;
  for (double d : distortion) {
    if (!std::isfinite(d)) return false;
  }
  return true;
}

bool CameraIntrinsics::has_distortion() const {
  for (double d : distortion) {
    if (d != 0.0) return true;
  }
  return false;
}

CameraIntrinsics intrinsics_from_diagonal_fov(int width, int height, double diagonal_fov_deg) {
  CameraIntrinsics c;
  c.width = width;
  c.height = height;
  const double half_diagonal = 0.5 * std::hypot(static_cast<double>(width), static_cast<double>(height));
  const double f = half_diagonal / std::tan(0.5 * diagonal_fov_deg * std::numbers::pi / 180.0);
  c.camera_matrix << f, 0, 0.5 * (width - 1),  //
      0, f, 0.5 * (height - 1),                //
      0, 0, 1;
  c.distortion.assign(5, 0.0);
  return c;
}

double vertical_fov_deg(int width, int height, double hfov_deg) {
  constexpr double kRad = std::numbers::pi / 180.0;
  return 2.0 * std::atan(std::tan(0.5 * hfov_deg * kRad) * height / width) / kRad;
}

CameraIntrinsics intrinsics_from_fov(int width, int height, double hfov_deg, double vfov_deg) {
  CameraIntrinsics c;
  c.width = width;
  c.height = height;
  const double fx = 0.5 * width / std::tan(0.5 * hfov_deg * std::numbers::pi / 180.0);
  const double fy = 0.5 * height / std::tan(0.5 * vfov_deg * std::numbers::pi / 180.0);
  c.camera_matrix << fx, 0, 0.5 * (width - 1),  // pixel centres at integers, as everywhere
      0, fy, 0.5 * (height - 1),                //
      0, 0, 1;
  c.distortion.assign(5, 0.0);
  return c;
}

Eigen::Vector2d project(const Eigen::Matrix3d& k, const CameraPose& pose, const Eigen::Vector3d& point_enu) {
  const Eigen::Vector3d in_cam = pose.enu_from_cam.transpose() * (point_enu - pose.position);
  return (k * in_cam).hnormalized();
}

double depth_of(const CameraPose& pose, const Eigen::Vector3d& point_enu) {
  return (pose.enu_from_cam.transpose() * (point_enu - pose.position)).z();
}

Eigen::Matrix3d cam_from_ground(const Eigen::Matrix3d& k, const CameraPose& pose) {
  const Eigen::Matrix3d cam_from_enu = pose.enu_from_cam.transpose();
  Eigen::Matrix3d m;
  m.col(0) = cam_from_enu.col(0);
  m.col(1) = cam_from_enu.col(1);
  m.col(2) = -cam_from_enu * pose.position;
  return k * m;
}

Eigen::Matrix3d ground_from_cam(const Eigen::Matrix3d& k, const CameraPose& pose) {
  return normalize_homography(cam_from_ground(k, pose).inverse());
}

bool pose_from_ground_homography(const Eigen::Matrix3d& k, const Eigen::Matrix3d& ground_from_cam,
                                 CameraPose* pose) {
  if (!ground_from_cam.allFinite() || std::abs(ground_from_cam.determinant()) < 1e-300) return false;
  Eigen::Matrix3d m = k.inverse() * ground_from_cam.inverse();  // lambda * [r1 r2 t]
  const double scale = 0.5 * (m.col(0).norm() + m.col(1).norm());
  if (!(scale > 0) || !std::isfinite(scale)) return false;
  m /= scale;
  // The ground under the image centre must lie in front of the camera (positive depth).
  const Eigen::Vector3d g = (ground_from_cam * Eigen::Vector3d(k(0, 2), k(1, 2), 1.0));
  if (std::abs(g.z()) < 1e-300) return false;
  if ((m * (g / g.z())).z() < 0) m = -m;
  Eigen::Matrix3d r;
  r.col(0) = m.col(0);
  r.col(1) = m.col(1);
  r.col(2) = m.col(0).cross(m.col(1));
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d cam_from_enu = svd.matrixU() * svd.matrixV().transpose();
  if (cam_from_enu.determinant() < 0) return false;
  pose->enu_from_cam = cam_from_enu.transpose();
  pose->position = -pose->enu_from_cam * m.col(2);
  return pose->position.allFinite() && pose->position.z() > 0;
}

}  // namespace skystitch
