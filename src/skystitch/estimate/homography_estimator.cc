#include "skystitch/estimate/homography_estimator.h"

#include <array>
#include <limits>

#include "skystitch/estimate/homography_solver.h"

namespace skystitch {

bool HomographyEstimator::fit_sample(const int* idx, Model* model) const {
  std::array<Eigen::Vector2d, 4> s, d;
  for (int k = 0; k < 4; ++k) {
    s[k] = (*src_)[idx[k]];
    d[k] = (*dst_)[idx[k]];
  }
  if (!solve_homography_4pt(s, d, model)) return false;
  // A homography that folds the sample (orientation flips between src and dst) is never a view of
  // the ground from above: reject it before it is scored.
  auto cross = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
    return (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
  };
  for (int k = 0; k < 4; ++k) {
    const int a = k, b = (k + 1) % 4, c = (k + 2) % 4;
    if (cross(s[a], s[b], s[c]) * cross(d[a], d[b], d[c]) < 0) return false;
  }
  return true;
}

double HomographyEstimator::squared_error(const Model& h, int i) const {
  const Eigen::Vector2d& p = (*src_)[i];
  const double z = h(2, 0) * p.x() + h(2, 1) * p.y() + h(2, 2);
  if (!(z > 1e-12)) return std::numeric_limits<double>::infinity();
  const double u = (h(0, 0) * p.x() + h(0, 1) * p.y() + h(0, 2)) / z - (*dst_)[i].x();
  const double v = (h(1, 0) * p.x() + h(1, 1) * p.y() + h(1, 2)) / z - (*dst_)[i].y();
  return u * u + v * v;
}

bool HomographyEstimator::fit_inliers(const std::vector<int>& inliers, Model* model) const {
  std::vector<Eigen::Vector2d> s, d;
  s.reserve(inliers.size());
  d.reserve(inliers.size());
  for (int i : inliers) {
    s.push_back((*src_)[i]);
    d.push_back((*dst_)[i]);
  }
  auto h = solve_homography_least_squares(s, d, gauss_newton_steps_);
  if (!h) return false;
  *model = *h;
  return true;
}

}  // namespace skystitch
