// The renderer's relief (renderer.h): height rasters under a frame and the ground a frame can see.
#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "skystitch/sim/renderer.h"

namespace skystitch {

double HeightRaster::at(double e, double n) const {
  const double x = std::clamp((e - origin.x()) / spacing_m, 0.0, cols - 1.0);
  const double y = std::clamp((n - origin.y()) / spacing_m, 0.0, rows - 1.0);
  const int x0 = std::min(static_cast<int>(x), cols - 2), y0 = std::min(static_cast<int>(y), rows - 2);
  const double fx = x - x0, fy = y - y0;
  const float* row0 = &heights[static_cast<size_t>(y0) * static_cast<size_t>(cols)];
  const float* row1 = row0 + cols;
  return (1 - fy) * ((1 - fx) * row0[x0] + fx * row0[x0 + 1]) +
         fy * ((1 - fx) * row1[x0] + fx * row1[x0 + 1]);
}

HeightRaster sample_heights(const Terrain& terrain, const Eigen::Vector4d& box, double spacing_m) {
  HeightRaster r;
  const double w = std::max(box[2] - box[0], 0.0), hgt = std::max(box[3] - box[1], 0.0);
  r.spacing_m = std::max(spacing_m, std::sqrt(w * hgt / 4e6));
  r.origin = {box[0], box[1]};
  r.cols = std::max(2, static_cast<int>(std::ceil(w / r.spacing_m)) + 1);
  r.rows = std::max(2, static_cast<int>(std::ceil(hgt / r.spacing_m)) + 1);
  r.heights.resize(static_cast<size_t>(r.cols) * static_cast<size_t>(r.rows));
  cv::parallel_for_(cv::Range(0, r.rows), [&](const cv::Range& rows) {
    for (int y = rows.start; y < rows.end; ++y) {
      for (int x = 0; x < r.cols; ++x)
        r.heights[static_cast<size_t>(y) * static_cast<size_t>(r.cols) + static_cast<size_t>(x)] =
            static_cast<float>(
                terrain.height(r.origin.x() + x * r.spacing_m, r.origin.y() + y * r.spacing_m));
    }
  });
  r.min_height = terrain.min_height();
  r.max_height = terrain.max_height();
  r.max_slope = terrain.max_slope();
  return r;
}

Eigen::Vector4d seen_ground_box(const Eigen::Vector3d& centre, const Eigen::Matrix3d& ray_from_img,
                                const cv::Rect& full, const Terrain& terrain) {
  Eigen::Vector4d box(1e18, 1e18, -1e18, -1e18);
  const double reach = 20.0 * std::max(centre.z() - terrain.min_height(), 1.0);
  for (int i = 0; i <= 16; ++i) {
    const double f = i / 16.0;
    for (const Eigen::Vector2d& p : {Eigen::Vector2d(full.x + f * full.width, full.y),
                                     Eigen::Vector2d(full.x + f * full.width, full.y + full.height),
                                     Eigen::Vector2d(full.x, full.y + f * full.height),
                                     Eigen::Vector2d(full.x + full.width, full.y + f * full.height)}) {
      const Eigen::Vector3d dir = ray_from_img * p.homogeneous();
      for (const double z : {terrain.min_height(), terrain.max_height()}) {
        const double drop = centre.z() - z;
        const Eigen::Vector2d across = dir.head<2>();
        const double t = dir.z() < -1e-9 ? drop / -dir.z() : 1e18;
        Eigen::Vector2d g = centre.head<2>() + t * across;
        if (!(t * across.norm() <= reach)) g = centre.head<2>() + reach * across.normalized();
        box[0] = std::min(box[0], g.x()), box[1] = std::min(box[1], g.y());
        box[2] = std::max(box[2], g.x()), box[3] = std::max(box[3], g.y());
      }
    }
  }
  const double margin = 0.5;
  return {box[0] - margin, box[1] - margin, box[2] + margin, box[3] + margin};
}

}  // namespace skystitch
