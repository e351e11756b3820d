#include "skystitch/geometry/homography.h"

#include <cmath>

#include <Eigen/Geometry>

namespace skystitch {

Eigen::Vector2d apply_homography(const Eigen::Matrix3d& h, const Eigen::Vector2d& src) {
  const Eigen::Vector3d p = h * src.homogeneous();
  return p.hnormalized();
}

Eigen::Matrix3d normalize_homography(const Eigen::Matrix3d& h) {
  const double norm = h.norm();
  if (norm == 0.0) return h;
  if (std::abs(h(2, 2)) > 1e-12 * norm) return h / h(2, 2);
  return h / norm;
}

Eigen::Matrix2d homography_jacobian(const Eigen::Matrix3d& h, const Eigen::Vector2d& src) {
  const Eigen::Vector3d p = h * src.homogeneous();
  const double inv_w = 1.0 / p.z();
  const double u = p.x() * inv_w, v = p.y() * inv_w;
  Eigen::Matrix2d j;
  j << (h(0, 0) - u * h(2, 0)) * inv_w, (h(0, 1) - u * h(2, 1)) * inv_w,  //
      (h(1, 0) - v * h(2, 0)) * inv_w, (h(1, 1) - v * h(2, 1)) * inv_w;
  return j;
}

}  // namespace skystitch
