#include "skystitch/estimate/homography_estimator.h"

#include <array>
#include <limits>

#include "skystitch/estimate/homography_solver.h"

namespace skystitch {

HomographyEstimator::HomographyEstimator(const std::vector<Eigen::Vector2d>* src,
                                         const std::vector<Eigen::Vector2d>* dst, int gauss_newton_steps)
    : src_(src), dst_(dst), gauss_newton_steps_(gauss_newton_steps) {
  const size_t n = src->size();
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& p : *src) mean += p;
  if (n > 0) mean /= static_cast<double>(n);
  for (auto* v : {&sx_, &sy_, &dx_, &dy_, &cx_, &cy_}) v->resize(n);
  for (size_t i = 0; i < n; ++i) {
    sx_[i] = static_cast<float>((*src)[i].x());
    sy_[i] = static_cast<float>((*src)[i].y());
    dx_[i] = static_cast<float>((*dst)[i].x());
    dy_[i] = static_cast<float>((*dst)[i].y());
    cx_[i] = static_cast<float>((*src)[i].x() - mean.x());
    cy_[i] = static_cast<float>((*src)[i].y() - mean.y());
  }
}

namespace {

// Branch-free so that it vectorises (4 or 8 lanes; the AVX2 clone is picked at run time).
__attribute__((target_clones("avx2", "default"))) void tally_packed(const float* sx, const float* sy, const float* dx,
                                                                      const float* dy, const float* cx, const float* cy,
                                                                      int n, const float* h, float t2, float* out) {
  float count = 0, mx = 0, my = 0, mxx = 0, myy = 0;
#pragma omp simd reduction(+ : count, mx, my, mxx, myy)
  for (int i = 0; i < n; ++i) {
    const float z = h[6] * sx[i] + h[7] * sy[i] + h[8];
    const float iz = 1.0f / z;
    const float ex = (h[0] * sx[i] + h[1] * sy[i] + h[2]) * iz - dx[i];
    const float ey = (h[3] * sx[i] + h[4] * sy[i] + h[5]) * iz - dy[i];
    const float m = (ex * ex + ey * ey < t2 && z > 1e-12f) ? 1.0f : 0.0f;
    count += m;
    mx += m * cx[i];
    my += m * cy[i];
    mxx += m * cx[i] * cx[i];
    myy += m * cy[i] * cy[i];
  }
  out[0] = count, out[1] = mx, out[2] = my, out[3] = mxx, out[4] = myy;
}

}  // namespace

HomographyEstimator::Tally HomographyEstimator::tally(const Model& h, double threshold2) const {
  // Scaled so that h22 = 1 when it is positive (z > 0 then means in front, as in squared_error).
  const double s = std::abs(h(2, 2)) > 1e-300 ? 1.0 / h(2, 2) : 1.0;
  float hf[9];
  for (int k = 0; k < 9; ++k) hf[k] = static_cast<float>(h(k / 3, k % 3) * s);
  float out[5];
  tally_packed(sx_.data(), sy_.data(), dx_.data(), dy_.data(), cx_.data(), cy_.data(), static_cast<int>(sx_.size()), hf,
               static_cast<float>(threshold2), out);
  Tally t;
  t.inliers = static_cast<int>(out[0]);
  t.sx = out[1], t.sy = out[2], t.sxx = out[3], t.syy = out[4];
  return t;
}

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
