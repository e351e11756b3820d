// Eigen <-> OpenCV for the 3x3 matrices handed to OpenCV's warps. Header only; the including target
// links opencv_core.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace skystitch {

inline cv::Mat cv_matrix(const Eigen::Matrix3d& m) {
  cv::Mat out(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out.at<double>(r, c) = m(r, c);
  return out;
}

}  // namespace skystitch
