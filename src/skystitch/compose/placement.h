// Where each source of a frame set lies on the canvas, as the renderers and the exposure model need
// it: the canvas box of its outline, cam_from_pano, its centre, and the gains it is drawn with.
// Shared by compose/'s files; not a public interface.
#pragma once

#include <array>
#include <cstdint>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/compose/compositor.h"
#include "skystitch/geometry/polygon.h"

namespace skystitch::compose_detail {

// The canvas pixels under the bounding box of a frame's outline, clipped to the canvas. False when
// the outline is off the canvas, not finite, or absurdly large (a placement near the horizon).
bool outline_roi(const Canvas& canvas, const Polygon& outline, cv::Rect* roi);

struct Placement {
  bool valid = false;
  const cv::Mat* image = nullptr;
  Eigen::Matrix3d cam_from_pano = Eigen::Matrix3d::Identity();
  cv::Rect bbox;  // in the canvas
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  cv::Vec3f gain{1, 1, 1};
  bool unit_gain = true;                           // every gain within 0.2 % of 1: nothing to apply
  std::array<uint16_t, 3> gain_q8{256, 256, 256};  // B, G, R gains x 256
};

Placement place_source(const Canvas& canvas, const ComposeSource& s);

// Bilinear sample of a BGR image at (u, v), inside it.
inline void bilinear(const cv::Mat& img, float u, float v, float* bgr) {
  const int x0 = static_cast<int>(u), y0 = static_cast<int>(v);
  const float fx = u - static_cast<float>(x0), fy = v - static_cast<float>(y0);
  const int x1 = std::min(x0 + 1, img.cols - 1), y1 = std::min(y0 + 1, img.rows - 1);
  const uint8_t* r0 = img.ptr<uint8_t>(y0);
  const uint8_t* r1 = img.ptr<uint8_t>(y1);
  for (int c = 0; c < 3; ++c) {
    const float top = r0[3 * x0 + c] + fx * (r0[3 * x1 + c] - r0[3 * x0 + c]);
    const float bottom = r1[3 * x0 + c] + fx * (r1[3 * x1 + c] - r1[3 * x0 + c]);
    bgr[c] = top + fy * (bottom - top);
  }
}

}  // namespace skystitch::compose_detail
