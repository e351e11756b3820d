#include "skystitch/compose/ground_crop.h"

#include <algorithm>
#include <cmath>

namespace skystitch {

GroundCrop ground_crop(const Eigen::Matrix3d& h, int width, int height, double max_stretch) {
  GroundCrop out;
  out.rect = cv::Rect(0, 0, width, height);
  if (width <= 0 || height <= 0 || !h.allFinite()) {
    out.empty = true;
    return out;
  }
  const double x1 = width - 1, y1 = height - 1;
  auto w_at = [&](double x, double y) { return h(2, 0) * x + h(2, 1) * y + h(2, 2); };
  const double corners[4] = {w_at(0, 0), w_at(x1, 0), w_at(x1, y1), w_at(0, y1)};
  // The sign that makes the steepest point positive (a homography's overall sign is arbitrary).
  double steepest = w_at(x1 / 2, y1 / 2);
  for (double w : corners)
    if (std::abs(w) > std::abs(steepest)) steepest = w;
  const double sign = steepest >= 0 ? 1.0 : -1.0;
  double w_max = sign * w_at(x1 / 2, y1 / 2);
  for (double w : corners) w_max = std::max(w_max, sign * w);
  if (!(w_max > 0)) {
    out.empty = true;
    return out;
  }
  const double floor_w = w_max / std::pow(std::max(1.0 + 1e-9, max_stretch), 2.0 / 3.0);
  double lowest = sign * corners[0];
  for (double w : corners) lowest = std::min(lowest, sign * w);
  if (lowest >= floor_w) return out;  // every pixel sees near ground (w is affine: extremes at corners)
  // w is affine in the image, so along each side's normal the band that keeps w >= floor_w is found
  // from the corners; keep the largest of the four one-sided bands.
  const double gx = sign * h(2, 0), gy = sign * h(2, 1);
  cv::Rect best;
  auto consider = [&](const cv::Rect& r) {
    if (r.width > 0 && r.height > 0 && r.area() > best.area()) best = r;
  };
  // Rows kept from row y0 to the bottom when w grows downwards (gy > 0), to the top otherwise;
  // the worst pixel of a row is at the column where gx * x is smallest.
  const double worst_x = gx >= 0 ? 0.0 : x1, worst_y = gy >= 0 ? 0.0 : y1;
  auto row_ok = [&](double y) { return sign * w_at(worst_x, y) >= floor_w; };
  auto col_ok = [&](double x) { return sign * w_at(x, worst_y) >= floor_w; };
  if (gy != 0) {
    const double y = (floor_w - sign * h(2, 2) - gx * worst_x) / gy;  // where the worst pixel reaches floor_w
    if (gy > 0) {
      const int y0 = std::clamp(static_cast<int>(std::ceil(y)), 0, height);
      if (y0 < height && row_ok(y0)) consider(cv::Rect(0, y0, width, height - y0));
    } else {
      const int yl = std::clamp(static_cast<int>(std::floor(y)), -1, height - 1);
      if (yl >= 0 && row_ok(yl)) consider(cv::Rect(0, 0, width, yl + 1));
    }
  }
  if (gx != 0) {
    const double x = (floor_w - sign * h(2, 2) - gy * worst_y) / gx;
    if (gx > 0) {
      const int x0 = std::clamp(static_cast<int>(std::ceil(x)), 0, width);
      if (x0 < width && col_ok(x0)) consider(cv::Rect(x0, 0, width - x0, height));
    } else {
      const int xl = std::clamp(static_cast<int>(std::floor(x)), -1, width - 1);
      if (xl >= 0 && col_ok(xl)) consider(cv::Rect(0, 0, xl + 1, height));
    }
  }
  out.cut = true;
  out.rect = best;
  out.empty = best.area() == 0;
  return out;
}

}  // namespace skystitch
