// Convex polygons in a plane (footprints, overlaps): clipping and area.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace skystitch {

using Polygon = std::vector<Eigen::Vector2d>;

// Signed area (positive for counter-clockwise vertices in a y-up frame).
double signed_area(const Polygon& polygon);
inline double polygon_area(const Polygon& polygon) {
  const double a = signed_area(polygon);
  return a < 0 ? -a : a;
}
// The intersection of a polygon with a convex polygon (Sutherland-Hodgman); either orientation.
Polygon clip_convex(const Polygon& subject, const Polygon& convex_clip);
// Whether p lies inside (or on) a convex polygon of either orientation.
bool convex_contains(const Polygon& convex, const Eigen::Vector2d& p);
// The rectangle [x0, x1] x [y0, y1] as a polygon.
Polygon rectangle(double x0, double y0, double x1, double y1);
// Every vertex through dst_from_src; empty when a vertex falls behind the homography's horizon.
Polygon transform_polygon(const Eigen::Matrix3d& dst_from_src, const Polygon& polygon);

}  // namespace skystitch
