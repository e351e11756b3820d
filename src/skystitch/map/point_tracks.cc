// Points of one keyframe found again in another (point_tracks.h).
#include "skystitch/map/point_tracks.h"

#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace skystitch {

std::vector<std::optional<Eigen::Vector2d>> track_points(const cv::Mat& from, const cv::Mat& to,
                                                         const Eigen::Matrix3d& to_from_from,
                                                         const std::vector<Eigen::Vector2d>& points,
                                                         double max_shift_px) {
  std::vector<std::optional<Eigen::Vector2d>> out(points.size());
  if (points.empty() || from.empty() || to.empty()) return out;
  cv::Matx33d h;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) h(r, c) = to_from_from(r, c);
  cv::Mat warped;
  cv::warpPerspective(to, warped, h, from.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                      cv::BORDER_CONSTANT);
  std::vector<cv::Point2f> start, tracked, back;
  for (const Eigen::Vector2d& x : points)
    start.emplace_back(static_cast<float>(x.x()), static_cast<float>(x.y()));
  std::vector<uchar> ok, ok_back;
  std::vector<float> err;
  const cv::TermCriteria stop(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01);
  // Two pyramid levels follow some 40 px of parallax; more would reach the black beyond `to`.
  const int levels = 2;
  cv::calcOpticalFlowPyrLK(from, warped, start, tracked, ok, err, cv::Size(21, 21), levels, stop);
  cv::calcOpticalFlowPyrLK(warped, from, tracked, back, ok_back, err, cv::Size(21, 21), levels, stop);
  for (size_t q = 0; q < start.size(); ++q) {
    if (!ok[q] || !ok_back[q]) continue;
    const Eigen::Vector2d s(start[q].x, start[q].y), t(tracked[q].x, tracked[q].y), bk(back[q].x, back[q].y);
    if ((bk - s).norm() > 0.25 || (t - s).norm() > max_shift_px) continue;
    if (t.x() < 10 || t.y() < 10 || t.x() > from.cols - 11 || t.y() > from.rows - 11) continue;
    const Eigen::Vector3d q3 = to_from_from * t.homogeneous();
    if (std::abs(q3.z()) < 1e-12) continue;
    const Eigen::Vector2d in_to = q3.hnormalized();
    if (in_to.x() < 10 || in_to.y() < 10 || in_to.x() > to.cols - 11 || in_to.y() > to.rows - 11) continue;
    out[q] = in_to;
  }
  return out;
}

}  // namespace skystitch
