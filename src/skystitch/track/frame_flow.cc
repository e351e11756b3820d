#include "skystitch/track/frame_flow.h"

#include <algorithm>
#include <stdexcept>
#include <vector>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "skystitch/estimate/homography_estimator.h"
#include "skystitch/estimate/ransac.h"

namespace skystitch {

OptionProblems FlowOptions::check() const {
  return OptionProblems()
      .at_least("max_points", max_points, 8)
      .at_least("min_spacing_px", min_spacing_px, 0.0)
      .require(corner_quality > 0 && corner_quality < 1, "corner_quality", corner_quality, "must be in (0, 1)")
      .require(window_px >= 5 && window_px % 2 == 1, "window_px", window_px, "must be odd and >= 5")
      .in_range("pyramid_levels", pyramid_levels, 0, 8)
      .above("max_forward_backward_px", max_forward_backward_px, 0.0)
      .above("inlier_threshold_px", inlier_threshold_px, 0.0)
      .at_least("ransac_iterations", ransac_iterations, 1)
      .at_least("min_inliers", min_inliers, 8)
      .in_range("reduced_retry_factor", reduced_retry_factor, 0, 16);
}

namespace {

FlowReport track_frames(const cv::Mat& prev, const cv::Mat& now, const FlowOptions& o,
                        const std::vector<cv::Point2f>& given, const std::vector<cv::Mat>* prev_pyr = nullptr,
                        const std::vector<cv::Mat>* now_pyr = nullptr) {
  FlowReport report;
  // Corners away from the border, where a window still fits after moderate motion.
  const int border = o.window_px;
  std::vector<cv::Point2f> start;
  for (const cv::Point2f& p : given)
    if (p.x >= border && p.y >= border && p.x < prev.cols - border && p.y < prev.rows - border) start.push_back(p);
  if (static_cast<int>(start.size()) < o.min_inliers) {
    start.clear();
    cv::Mat mask = cv::Mat::zeros(prev.size(), CV_8U);
    if (prev.cols > 2 * border && prev.rows > 2 * border)
      mask(cv::Rect(border, border, prev.cols - 2 * border, prev.rows - 2 * border)).setTo(255);
    cv::goodFeaturesToTrack(prev, start, o.max_points, o.corner_quality, o.min_spacing_px, mask, 7);
  }
  report.corners = static_cast<int>(start.size());
  if (report.corners < o.min_inliers) {
    report.reason = "too few corners (textureless frame?)";
    return report;
  }
  std::vector<cv::Point2f> forward, backward;
  std::vector<uchar> ok_f, ok_b;
  std::vector<float> err;
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  const cv::Size win(o.window_px, o.window_px);
  const bool pyramids = prev_pyr != nullptr && now_pyr != nullptr;
  const cv::_InputArray a = pyramids ? cv::_InputArray(*prev_pyr) : cv::_InputArray(prev);
  const cv::_InputArray b = pyramids ? cv::_InputArray(*now_pyr) : cv::_InputArray(now);
  cv::calcOpticalFlowPyrLK(a, b, start, forward, ok_f, err, win, o.pyramid_levels, term);
  backward = start;
  cv::calcOpticalFlowPyrLK(b, a, forward, backward, ok_b, err, win, o.pyramid_levels, term,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  std::vector<Eigen::Vector2d> src, dst;
  for (size_t k = 0; k < start.size(); ++k) {
    if (!ok_f[k] || !ok_b[k]) continue;
    const Eigen::Vector2d s(start[k].x, start[k].y), b(backward[k].x, backward[k].y);
    if ((b - s).norm() > o.max_forward_backward_px) continue;
    src.push_back(s);
    dst.emplace_back(forward[k].x, forward[k].y);
  }
  report.tracked = static_cast<int>(src.size());
  if (report.tracked < o.min_inliers) {
    report.reason = "too few consistent tracks (blur, fast motion?)";
    return report;
  }
  RansacOptions ro;
  ro.iterations = o.ransac_iterations;
  ro.inlier_threshold_px = o.inlier_threshold_px;
  ro.min_inliers = o.min_inliers;
  ro.random_seed = o.random_seed;
  ro.score = RansacScore::kInlierSpread;
  const HomographyEstimator est(&src, &dst);
  const auto r = ransac(est, ro);
  report.inliers = r.inliers;
  report.rms_px = r.rms_px;
  if (!r.success) {
    report.reason = "tracks disagree (moving objects or non-planar scene?)";
    return report;
  }
  report.success = true;
  report.now_from_prev = r.model;
  return report;
}

}  // namespace

std::vector<cv::Mat> flow_pyramid(const cv::Mat& gray, const FlowOptions& o) {
  std::vector<cv::Mat> pyramid;
  cv::buildOpticalFlowPyramid(gray, pyramid, cv::Size(o.window_px, o.window_px), o.pyramid_levels, true);
  return pyramid;
}

FlowReport estimate_frame_flow(const cv::Mat& prev, const cv::Mat& now, const FlowOptions& o,
                               const std::vector<cv::Point2f>& corners, const std::vector<cv::Mat>* prev_pyramid,
                               const std::vector<cv::Mat>* pyramid) {
  o.check().throw_if_invalid("estimate_frame_flow");
  if (prev.type() != CV_8UC1 || now.type() != CV_8UC1 || prev.size() != now.size())
    throw std::invalid_argument("estimate_frame_flow: expects two CV_8UC1 frames of one size");
  FlowReport full = track_frames(prev, now, o, corners, prev_pyramid, pyramid);
  const int f = o.reduced_retry_factor;
  if (full.success || f < 2 || prev.cols < 16 * f || prev.rows < 16 * f) return full;
  // Both frames reduced (area average) and smoothed alike: a blur of sigma s at full resolution is
  // s / f there, and the common smoothing drowns the difference between sharp and blurred.
  cv::Mat small_prev, small_now;
  const cv::Size size(prev.cols / f, prev.rows / f);
  cv::resize(prev, small_prev, size, 0, 0, cv::INTER_AREA);
  cv::resize(now, small_now, size, 0, 0, cv::INTER_AREA);
  cv::GaussianBlur(small_prev, small_prev, cv::Size(0, 0), 1.5);
  cv::GaussianBlur(small_now, small_now, cv::Size(0, 0), 1.5);
  FlowOptions so = o;
  so.min_spacing_px = o.min_spacing_px / f;
  so.window_px = std::max(5, (o.window_px / 2) | 1);
  so.pyramid_levels = std::max(0, o.pyramid_levels - 1);
  so.inlier_threshold_px = std::max(0.25, o.inlier_threshold_px / 2);
  FlowReport small = track_frames(small_prev, small_now, so, {});
  if (!small.success) {
    full.reason += "; reduced retry: " + small.reason;
    return full;
  }
  // Pixel centres: x_small = (x + 0.5) * sx - 0.5, per axis.
  const double sx = static_cast<double>(size.width) / prev.cols, sy = static_cast<double>(size.height) / prev.rows;
  Eigen::Matrix3d s;
  s << sx, 0, 0.5 * sx - 0.5, 0, sy, 0.5 * sy - 0.5, 0, 0, 1;
  small.now_from_prev = s.inverse() * small.now_from_prev * s;
  small.now_from_prev /= small.now_from_prev(2, 2);
  small.rms_px /= std::min(sx, sy);
  small.reduced = true;
  return small;
}

}  // namespace skystitch
