#include "skystitch/geometry/homography.h"

#include <cmath>
#include <complex>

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

bool fit_similarity(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to,
                    Eigen::Matrix3d* to_from_from) {
  if (from.size() < 2 || from.size() != to.size()) return false;
  std::complex<double> pm = 0, qm = 0;
  for (size_t k = 0; k < from.size(); ++k) pm += std::complex<double>(from[k].x(), from[k].y()),
                                           qm += std::complex<double>(to[k].x(), to[k].y());
  pm /= static_cast<double>(from.size());
  qm /= static_cast<double>(from.size());
  std::complex<double> num = 0;
  double den = 0;
  for (size_t k = 0; k < from.size(); ++k) {
    const std::complex<double> p = std::complex<double>(from[k].x(), from[k].y()) - pm;
    num += (std::complex<double>(to[k].x(), to[k].y()) - qm) * std::conj(p);
    den += std::norm(p);
  }
  if (!(den > 0)) return false;
  const std::complex<double> a = num / den, b = qm - a * pm;
  if (!std::isfinite(a.real()) || !std::isfinite(a.imag()) || !std::isfinite(b.real()) || !std::isfinite(b.imag()))
    return false;
  *to_from_from << a.real(), -a.imag(), b.real(), a.imag(), a.real(), b.imag(), 0, 0, 1;
  return true;
}

}  // namespace skystitch
