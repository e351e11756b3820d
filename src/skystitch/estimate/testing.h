// Helpers shared by the estimation tests (not installed).
#pragma once

#include <cmath>

#include <Eigen/Core>

#include "skystitch/geometry/homography.h"

namespace skystitch::testing {

// RMS of |a x - b x| over a grid of points x with the given step in [x0, x1] x [y0, y1]
// (default: the 1280 x 1024 image), pixels of the destination.
inline double homography_rms(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b, int x0 = 0, int y0 = 0,
                             int x1 = 1279, int y1 = 1023, int step = 64) {
  double sum = 0;
  int n = 0;
  for (int y = y0; y <= y1; y += step) {
    for (int x = x0; x <= x1; x += step, ++n) {
      sum += (apply_homography(a, {double(x), double(y)}) - apply_homography(b, {double(x), double(y)})).squaredNorm();
    }
  }
  return std::sqrt(sum / n);
}

}  // namespace skystitch::testing
