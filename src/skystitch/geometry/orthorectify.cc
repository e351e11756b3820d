#include "skystitch/geometry/orthorectify.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "skystitch/util/units.h"

namespace skystitch {

Eigen::Matrix3d virtual_from_cam(const Eigen::Matrix3d& enu_from_cam) {
  const Eigen::Matrix3d virtual_from_enu = Eigen::Vector3d(1, -1, -1).asDiagonal();
  return virtual_from_enu * enu_from_cam;
}

Eigen::Matrix3d orthorectification(const Eigen::Matrix3d& k, const Eigen::Matrix3d& enu_from_cam) {
  return k * virtual_from_cam(enu_from_cam) * k.inverse();
}

double orthorectified_tilt_deg(const Eigen::Matrix3d& h, const Eigen::Matrix3d& ki, const Eigen::Matrix3d& ri,
                               const Eigen::Matrix3d& kj, const Eigen::Matrix3d& rj) {
  const Eigen::Matrix3d hv = virtual_from_cam(rj) * kj.inverse() * h * ki * virtual_from_cam(ri).transpose();
  if (!hv.allFinite()) return 90.0;
  const double lambda = std::sqrt(0.5 * (hv.col(0).squaredNorm() + hv.col(1).squaredNorm()));
  if (!(lambda > 1e-12)) return 90.0;
  // Viewed from above, both frames see the ground in front: the plane's image keeps its orientation.
  if (hv.block<2, 2>(0, 0).determinant() <= 0) return 90.0;
  const double s = std::hypot(hv(2, 0), hv(2, 1)) / lambda;
  return std::asin(std::clamp(s, 0.0, 1.0)) * kRadToDeg;
}

}  // namespace skystitch
