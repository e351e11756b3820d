#include "skystitch/compose/canvas.h"

#include <algorithm>
#include <cmath>

namespace skystitch {

Eigen::Matrix3d Canvas::pano_from_ground() const {
  Eigen::Matrix3d m;
  m << 1.0 / gsd_m, 0, -e0_m / gsd_m, 0, -1.0 / gsd_m, n0_m / gsd_m, 0, 0, 1;
  return m;
}

Eigen::Matrix3d Canvas::ground_from_pano() const {
  Eigen::Matrix3d m;
  m << gsd_m, 0, e0_m, 0, -gsd_m, n0_m, 0, 0, 1;
  return m;
}

Canvas make_canvas(const std::vector<Polygon>& footprints, double native_gsd_m, const CanvasOptions& o) {
  Canvas c;
  double e_min = 1e300, e_max = -1e300, n_min = 1e300, n_max = -1e300;
  for (const Polygon& p : footprints) {
    for (const Eigen::Vector2d& q : p) {
      if (!q.allFinite()) continue;
      e_min = std::min(e_min, q.x()), e_max = std::max(e_max, q.x());
      n_min = std::min(n_min, q.y()), n_max = std::max(n_max, q.y());
    }
  }
  if (!(e_max > e_min) || !(n_max > n_min)) return c;
  e_min -= o.margin_m, e_max += o.margin_m, n_min -= o.margin_m, n_max += o.margin_m;
  double gsd = o.gsd_m > 0 ? o.gsd_m : native_gsd_m;
  if (!(gsd > 0)) gsd = 0.05;
  const double longer = std::max(e_max - e_min, n_max - n_min);
  gsd = std::max(gsd, longer / (o.max_side_px - 2));
  c.gsd_m = gsd;
  c.width = std::max(2, 2 * static_cast<int>(std::ceil((e_max - e_min) / gsd / 2)));
  c.height = std::max(2, 2 * static_cast<int>(std::ceil((n_max - n_min) / gsd / 2)));
  c.e0_m = e_min + 0.5 * gsd;
  c.n0_m = n_max - 0.5 * gsd;
  return c;
}

}  // namespace skystitch
