#include "skystitch/compose/placement.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

#include "skystitch/geometry/homography.h"

namespace skystitch::compose_detail {

bool outline_roi(const Canvas& canvas, const Polygon& outline, cv::Rect* roi) {
  if (outline.empty()) return false;
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const Eigen::Vector2d& p : outline) {
    if (!p.allFinite()) return false;
    x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y()), x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
  }
  const double big = 1e7;
  if (x1 < 0 || y1 < 0 || x0 > canvas.width - 1 || y0 > canvas.height - 1 || x1 - x0 > big || y1 - y0 > big)
    return false;
  roi->x = static_cast<int>(std::floor(std::max(x0, 0.0)));
  roi->y = static_cast<int>(std::floor(std::max(y0, 0.0)));
  roi->width = static_cast<int>(std::ceil(std::min(x1, canvas.width - 1.0))) - roi->x + 1;
  roi->height = static_cast<int>(std::ceil(std::min(y1, canvas.height - 1.0))) - roi->y + 1;
  *roi &= cv::Rect(0, 0, canvas.width, canvas.height);
  return roi->width > 0 && roi->height > 0;
}

Placement place_source(const Canvas& canvas, const ComposeSource& s) {
  Placement p;
  const cv::Mat& img = *s.image;
  const Polygon outline = transform_polygon(s.pano_from_cam, rectangle(0, 0, img.cols - 1, img.rows - 1));
  if (!outline_roi(canvas, outline, &p.bbox)) return p;
  p.cam_from_pano = s.pano_from_cam.inverse();
  if (!p.cam_from_pano.allFinite()) return p;
  p.image = &img;
  p.centre = apply_homography(s.pano_from_cam, {(img.cols - 1) / 2.0, (img.rows - 1) / 2.0});
  p.valid = p.centre.allFinite();
  return p;
}

}  // namespace skystitch::compose_detail
