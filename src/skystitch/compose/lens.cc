#include "skystitch/compose/lens.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace skystitch {

namespace {

cv::Mat camera_matrix_of(const CameraIntrinsics& k) {
  cv::Mat m(3, 3, CV_64F);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.at<double>(r, c) = k.camera_matrix(r, c);
  return m;
}

}  // namespace

LensCorrection::LensCorrection(const CameraIntrinsics& k) {
  if (!k.has_distortion() || k.width <= 0 || k.height <= 0) return;
  const cv::Mat km = camera_matrix_of(k);
  cv::initUndistortRectifyMap(km, k.distortion, cv::noArray(), km, cv::Size(k.width, k.height), CV_16SC2,
                              map_x_, map_y_);
}

cv::Mat LensCorrection::undistort(const cv::Mat& frame) const {
  if (!active() || frame.cols != map_x_.cols || frame.rows != map_x_.rows) return frame;
  cv::Mat out;
  cv::remap(frame, out, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(0));
  return out;
}

LensDistortion::LensDistortion(const CameraIntrinsics& k) {
  if (!k.has_distortion() || k.width <= 0 || k.height <= 0) return;
  std::vector<cv::Point2f> distorted;
  distorted.reserve(static_cast<size_t>(k.width) * k.height);
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) distorted.emplace_back(static_cast<float>(x), static_cast<float>(y));
  std::vector<cv::Point2f> pinhole;
  const cv::Mat km = camera_matrix_of(k);
  cv::undistortPoints(distorted, pinhole, km, k.distortion, cv::noArray(), km,
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 1e-6));
  float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
  for (const cv::Point2f& p : pinhole) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) continue;
    x0 = std::min(x0, p.x), y0 = std::min(y0, p.y), x1 = std::max(x1, p.x), y1 = std::max(y1, p.y);
  }
  if (!(x1 >= x0)) return;
  const int bx = static_cast<int>(std::floor(x0)) - 2, by = static_cast<int>(std::floor(y0)) - 2;
  roi_ = cv::Rect(bx, by, static_cast<int>(std::ceil(x1)) + 3 - bx, static_cast<int>(std::ceil(y1)) + 3 - by);
  map_x_.create(k.height, k.width, CV_32FC1);
  map_y_.create(k.height, k.width, CV_32FC1);
  for (int y = 0; y < k.height; ++y) {
    for (int x = 0; x < k.width; ++x) {
      const cv::Point2f& p = pinhole[static_cast<size_t>(y) * k.width + x];
      map_x_.at<float>(y, x) = p.x - static_cast<float>(roi_.x);
      map_y_.at<float>(y, x) = p.y - static_cast<float>(roi_.y);
    }
  }
}

cv::Mat LensDistortion::distort(const cv::Mat& render) const {
  if (!active()) return render;
  cv::Mat out;
  cv::remap(render, out, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar::all(0));
  return out;
}

}  // namespace skystitch
