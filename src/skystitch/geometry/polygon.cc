#include "skystitch/geometry/polygon.h"

#include <Eigen/Dense>

namespace skystitch {

double signed_area(const Polygon& p) {
  double a = 0;
  for (size_t i = 0, n = p.size(); i < n; ++i) {
    const Eigen::Vector2d& u = p[i];
    const Eigen::Vector2d& v = p[(i + 1) % n];
    a += u.x() * v.y() - v.x() * u.y();
  }
  return 0.5 * a;
}

Polygon clip_convex(const Polygon& subject, const Polygon& clip) {
  if (subject.size() < 3 || clip.size() < 3) return {};
  const double orientation = signed_area(clip) >= 0 ? 1.0 : -1.0;
  Polygon out = subject;
  for (size_t e = 0; e < clip.size() && !out.empty(); ++e) {
    const Eigen::Vector2d a = clip[e], b = clip[(e + 1) % clip.size()];
    auto side = [&](const Eigen::Vector2d& p) {
      return orientation * ((b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x()));
    };
    Polygon in = std::move(out);
    out.clear();
    for (size_t i = 0; i < in.size(); ++i) {
      const Eigen::Vector2d& p = in[i];
      const Eigen::Vector2d& q = in[(i + 1) % in.size()];
      const double sp = side(p), sq = side(q);
      if (sp >= 0) out.push_back(p);
      if ((sp >= 0) != (sq >= 0)) {
        const double t = sp / (sp - sq);
        out.push_back(p + t * (q - p));
      }
    }
  }
  return out.size() >= 3 ? out : Polygon{};
}

bool convex_contains(const Polygon& c, const Eigen::Vector2d& p) {
  if (c.size() < 3) return false;
  const double orientation = signed_area(c) >= 0 ? 1.0 : -1.0;
  for (size_t e = 0; e < c.size(); ++e) {
    const Eigen::Vector2d& a = c[e];
    const Eigen::Vector2d& b = c[(e + 1) % c.size()];
    if (orientation * ((b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x())) < 0) return false;
  }
  return true;
}

Polygon rectangle(double x0, double y0, double x1, double y1) {
  return {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}};
}

Polygon transform_polygon(const Eigen::Matrix3d& h, const Polygon& polygon) {
  Polygon out;
  out.reserve(polygon.size());
  double sign = 0;
  for (const Eigen::Vector2d& p : polygon) {
    const Eigen::Vector3d q = h * Eigen::Vector3d(p.x(), p.y(), 1.0);
    if (sign == 0) sign = q.z() >= 0 ? 1 : -1;
    if (!(q.z() * sign > 1e-12)) return {};
    out.emplace_back(q.x() / q.z(), q.y() / q.z());
  }
  return out;
}

}  // namespace skystitch
