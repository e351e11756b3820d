#include "skystitch/estimate/homography_solver.h"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "skystitch/geometry/homography.h"

namespace skystitch {

bool solve_homography_4pt(const std::array<Eigen::Vector2d, 4>& src, const std::array<Eigen::Vector2d, 4>& dst,
                          Eigen::Matrix3d* dst_from_src) {
  // Shift and scale both point sets for conditioning (pixel coordinates in the thousands would
  // otherwise lose digits in the products below).
  auto frame = [](const std::array<Eigen::Vector2d, 4>& p, Eigen::Vector2d* c, double* s) {
    *c = (p[0] + p[1] + p[2] + p[3]) / 4.0;
    double d = 0;
    for (const auto& q : p) d += (q - *c).norm();
    *s = d > 1e-12 ? 4.0 / d : 0.0;
  };
  Eigen::Vector2d cs, cd;
  double ss, sd;
  frame(src, &cs, &ss);
  frame(dst, &cd, &sd);
  if (ss == 0.0 || sd == 0.0) return false;

  // Both point sets normalised, each mapped from the unit square's corners (0,0), (1,0), (1,1), (0,1)
  // in closed form (Heckbert 1989, "Fundamentals of texture mapping", projective mapping of a square
  // to a quadrilateral), and hn = dst_from_square * square_from_src: a few dozen operations instead
  // of eliminating the 8x8 system, which was most of RANSAC's time.
  std::array<Eigen::Vector2d, 4> a, b;
  for (int i = 0; i < 4; ++i) {
    a[i] = (src[i] - cs) * ss;
    b[i] = (dst[i] - cd) * sd;
  }
  // Three collinear points of either set: no homography (areas are ~1 after normalisation).
  auto general = [](const std::array<Eigen::Vector2d, 4>& p) {
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d& p0 = p[k];
      const Eigen::Vector2d& p1 = p[(k + 1) % 4];
      const Eigen::Vector2d& p2 = p[(k + 2) % 4];
      if (std::abs((p1 - p0).x() * (p2 - p0).y() - (p1 - p0).y() * (p2 - p0).x()) < 1e-6) return false;
    }
    return true;
  };
  if (!general(a) || !general(b)) return false;
  auto from_square = [](const std::array<Eigen::Vector2d, 4>& q, Eigen::Matrix3d* m) {
    const double sx = q[0].x() - q[1].x() + q[2].x() - q[3].x(), sy = q[0].y() - q[1].y() + q[2].y() - q[3].y();
    const double dx1 = q[1].x() - q[2].x(), dx2 = q[3].x() - q[2].x();
    const double dy1 = q[1].y() - q[2].y(), dy2 = q[3].y() - q[2].y();
    const double den = dx1 * dy2 - dx2 * dy1;
    if (std::abs(den) < 1e-12) return false;
    const double g = (sx * dy2 - dx2 * sy) / den, h = (dx1 * sy - sx * dy1) / den;
    *m << q[1].x() - q[0].x() + g * q[1].x(), q[3].x() - q[0].x() + h * q[3].x(), q[0].x(),
        q[1].y() - q[0].y() + g * q[1].y(), q[3].y() - q[0].y() + h * q[3].y(), q[0].y(), g, h, 1.0;
    return true;
  };
  Eigen::Matrix3d ma, mb;
  if (!from_square(a, &ma) || !from_square(b, &mb)) return false;
  const double det = ma.determinant();
  if (!(std::abs(det) > 1e-12)) return false;
  // The adjugate stands in for the inverse: a homography is defined up to scale.
  Eigen::Matrix3d adj;
  adj << ma(1, 1) * ma(2, 2) - ma(1, 2) * ma(2, 1), ma(0, 2) * ma(2, 1) - ma(0, 1) * ma(2, 2),
      ma(0, 1) * ma(1, 2) - ma(0, 2) * ma(1, 1), ma(1, 2) * ma(2, 0) - ma(1, 0) * ma(2, 2),
      ma(0, 0) * ma(2, 2) - ma(0, 2) * ma(2, 0), ma(0, 2) * ma(1, 0) - ma(0, 0) * ma(1, 2),
      ma(1, 0) * ma(2, 1) - ma(1, 1) * ma(2, 0), ma(0, 1) * ma(2, 0) - ma(0, 0) * ma(2, 1),
      ma(0, 0) * ma(1, 1) - ma(0, 1) * ma(1, 0);
  const Eigen::Matrix3d hn = mb * adj;
  Eigen::Matrix3d ts, td_inv;
  ts << ss, 0, -ss * cs.x(), 0, ss, -ss * cs.y(), 0, 0, 1;
  td_inv << 1 / sd, 0, cd.x(), 0, 1 / sd, cd.y(), 0, 0, 1;
  const Eigen::Matrix3d h = td_inv * hn * ts;
  if (!h.allFinite() || std::abs(h(2, 2)) < 1e-12) return false;
  *dst_from_src = h / h(2, 2);
  return true;
}

namespace {

Eigen::Matrix3d hartley(const std::vector<Eigen::Vector2d>& p) {
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (const auto& q : p) c += q;
  c /= static_cast<double>(p.size());
  double d = 0;
  for (const auto& q : p) d += (q - c).norm();
  d /= static_cast<double>(p.size());
  const double s = d > 1e-12 ? std::sqrt(2.0) / d : 1.0;
  Eigen::Matrix3d t;
  t << s, 0, -s * c.x(), 0, s, -s * c.y(), 0, 0, 1;
  return t;
}

}  // namespace

Eigen::Matrix3d refine_homography_gauss_newton(const std::vector<Eigen::Vector2d>& src,
                                               const std::vector<Eigen::Vector2d>& dst, const Eigen::Matrix3d& initial,
                                               int steps) {
  // Conditioning: solve for the homography between Hartley-normalised coordinates.
  const Eigen::Matrix3d ts = hartley(src), td = hartley(dst);
  Eigen::Matrix3d h = normalize_homography(td * initial * ts.inverse());
  std::vector<Eigen::Vector2d> s(src.size()), d(dst.size());
  for (size_t i = 0; i < src.size(); ++i) {
    s[i] = apply_homography(ts, src[i]);
    d[i] = apply_homography(td, dst[i]);
  }
  auto cost = [&](const Eigen::Matrix3d& m) {
    double c = 0;
    for (size_t i = 0; i < s.size(); ++i) c += (apply_homography(m, s[i]) - d[i]).squaredNorm();
    return c;
  };
  double current = cost(h);
  for (int it = 0; it < steps; ++it) {
    Eigen::Matrix<double, 8, 8> jtj = Eigen::Matrix<double, 8, 8>::Zero();
    Eigen::Matrix<double, 8, 1> jtr = Eigen::Matrix<double, 8, 1>::Zero();
    for (size_t i = 0; i < s.size(); ++i) {
      const double x = s[i].x(), y = s[i].y();
      const Eigen::Vector3d p = h * Eigen::Vector3d(x, y, 1);
      const double w = 1.0 / p.z();
      const double u = p.x() * w, v = p.y() * w;
      Eigen::Matrix<double, 2, 8> j;
      j << x * w, y * w, w, 0, 0, 0, -u * x * w, -u * y * w, 0, 0, 0, x * w, y * w, w, -v * x * w, -v * y * w;
      const Eigen::Vector2d r(u - d[i].x(), v - d[i].y());
      jtj += j.transpose() * j;
      jtr += j.transpose() * r;
    }
    const Eigen::Matrix<double, 8, 1> delta = jtj.ldlt().solve(-jtr);
    if (!delta.allFinite()) break;
    Eigen::Matrix3d next = h;
    for (int k = 0; k < 8; ++k) next(k / 3, k % 3) += delta(k);
    const double c = cost(next);
    if (!(c <= current)) break;
    const bool converged = current - c < 1e-12 * (1 + current);
    h = next;
    current = c;
    if (converged) break;
  }
  return normalize_homography(td.inverse() * h * ts);
}

std::optional<Eigen::Matrix3d> solve_homography_least_squares(const std::vector<Eigen::Vector2d>& src,
                                                              const std::vector<Eigen::Vector2d>& dst,
                                                              int gauss_newton_steps) {
  if (src.size() != dst.size() || src.size() < 4) return std::nullopt;
  const Eigen::Matrix3d ts = hartley(src), td = hartley(dst);
  // Normal equations of the DLT rows: a 9x9 symmetric matrix; its eigenvector of the smallest
  // eigenvalue is the algebraic solution.
  Eigen::Matrix<double, 9, 9> ata = Eigen::Matrix<double, 9, 9>::Zero();
  for (size_t i = 0; i < src.size(); ++i) {
    const Eigen::Vector2d a = apply_homography(ts, src[i]);
    const Eigen::Vector2d b = apply_homography(td, dst[i]);
    Eigen::Matrix<double, 9, 1> r0, r1;
    r0 << a.x(), a.y(), 1, 0, 0, 0, -b.x() * a.x(), -b.x() * a.y(), -b.x();
    r1 << 0, 0, 0, a.x(), a.y(), 1, -b.y() * a.x(), -b.y() * a.y(), -b.y();
    ata += r0 * r0.transpose() + r1 * r1.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> eig(ata);
  if (eig.info() != Eigen::Success) return std::nullopt;
  // Degenerate (collinear) input leaves a second near-zero eigenvalue.
  if (eig.eigenvalues()(1) < 1e-10 * std::max(1.0, eig.eigenvalues()(8))) return std::nullopt;
  const Eigen::Matrix<double, 9, 1> hv = eig.eigenvectors().col(0);
  Eigen::Matrix3d hn;
  hn << hv(0), hv(1), hv(2), hv(3), hv(4), hv(5), hv(6), hv(7), hv(8);
  Eigen::Matrix3d h = td.inverse() * hn * ts;
  if (!h.allFinite() || std::abs(h(2, 2)) < 1e-12) return std::nullopt;
  h = normalize_homography(h);
  if (gauss_newton_steps > 0) h = refine_homography_gauss_newton(src, dst, h, gauss_newton_steps);
  if (!h.allFinite()) return std::nullopt;
  return h;
}

}  // namespace skystitch
