// Dense parallax heights (mapper.h): many more ground points than the ties' matches, tracked
// between the tied keyframes after the final solve and triangulated under its poses.
#include <algorithm>
#include <cmath>
#include <optional>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/map/mapper.h"
#include "skystitch/map/point_tracks.h"

namespace skystitch {

namespace {

// Large photos are tracked at a reduced size (the JPEG decoded at 1/2, 1/4 or 1/8: libjpeg's own
// scaling), their longer side at most this.
constexpr int kTrackSide = 1600;

int reduction_of(const MapKeyframe& k) {
  int r = 1;
  while (r < 8 && std::max(k.width, k.height) > kTrackSide * r) r *= 2;
  return r;
}

cv::Mat grey(const KeyframeData* k, int reduction) {
  if (k == nullptr) return cv::Mat();
  const int flag = reduction == 8   ? cv::IMREAD_REDUCED_GRAYSCALE_8
                   : reduction == 4 ? cv::IMREAD_REDUCED_GRAYSCALE_4
                   : reduction == 2 ? cv::IMREAD_REDUCED_GRAYSCALE_2
                                    : cv::IMREAD_GRAYSCALE;
  try {
    return cv::imdecode(k->jpeg, flag);
  } catch (const cv::Exception&) {
    return cv::Mat();
  }
}

}  // namespace

std::vector<HeightSample> Mapper::dense_parallax_samples(int corners, double max_px, ThreadPool* pool) const {
  // Each pair of keyframes once, from the ties the solve kept.
  std::vector<size_t> ties;
  for (size_t t = 0; t < ties_.size(); ++t) {
    const TiePoints& tie = ties_[t];
    const MapKeyframe& a = keyframes_[static_cast<size_t>(tie.i)];
    const MapKeyframe& b = keyframes_[static_cast<size_t>(tie.j)];
    if (a.state == KeyframeState::kUnplaced || b.state == KeyframeState::kUnplaced) continue;
    size_t kept = 0;
    for (size_t q = 0; q < tie.points.size(); ++q) kept += !tie.is_rejected(q);
    if (kept >= 20) ties.push_back(t);
  }
  std::vector<std::vector<HeightSample>> found(ties.size());
  parallel_for(pool, ties.size(), [&](size_t n) {
    const TiePoints& tie = ties_[ties[n]];
    const size_t i = static_cast<size_t>(tie.i), j = static_cast<size_t>(tie.j);
    const MapKeyframe &a = keyframes_[i], &b = keyframes_[j];
    const int r = std::max(reduction_of(a), reduction_of(b));
    // Read for this pair alone: the store, spilled before the final solve, stays so (its memory is
    // the heights' now).
    const cv::Mat grey_a = grey(keyframe_data(i, false).get(), r),
                  grey_b = grey(keyframe_data(j, false).get(), r);
    if (grey_a.empty() || grey_b.empty()) return;
    std::vector<cv::Point2f> at;
    cv::Mat mask(grey_a.size(), CV_8U, cv::Scalar(0));
    const int border = std::min(16, std::min(grey_a.cols, grey_a.rows) / 4);
    mask(cv::Rect(border, border, grey_a.cols - 2 * border, grey_a.rows - 2 * border)).setTo(255);
    const double spacing = std::sqrt(static_cast<double>(grey_a.total()) / std::max(1, corners));
    cv::goodFeaturesToTrack(grey_a, at, corners, 0.002, std::max(3.0, 0.5 * spacing), mask, 5);
    std::vector<Eigen::Vector2d> points;  // in the reduced pictures
    for (const cv::Point2f& p : at) points.emplace_back(p.x, p.y);
    // full = reduced * r (pixel centres: (x + 0.5) r - 0.5)
    Eigen::Matrix3d full_from_reduced;
    full_from_reduced << r, 0, 0.5 * (r - 1), 0, r, 0.5 * (r - 1), 0, 0, 1;
    const Eigen::Matrix3d b_from_a =
        full_from_reduced.inverse() * ground_from_cam(j).inverse() * ground_from_cam(i) * full_from_reduced;
    const auto in_b = track_points(grey_a, grey_b, b_from_a, points, options_.max_parallax_px / r);
    const double limit = max_px * r * std::max<double>({1.0, a.detect_scale, b.detect_scale});
    for (size_t q = 0; q < points.size(); ++q) {
      if (!in_b[q]) continue;
      const Eigen::Vector2d xa = (full_from_reduced * points[q].homogeneous()).hnormalized();
      const Eigen::Vector2d xb = (full_from_reduced * in_b[q]->homogeneous()).hnormalized();
      const auto p = rays_meet(a, xa, b, xb, std::pow(std::sin(2.0 * M_PI / 180.0), 2));
      if (!p || std::abs(p->z() - a.ground_height_m) > 3.0 * options_.graph.relief_sigma_m) continue;
      const double ra = (reproject(a.camera_matrix, a.pose, *p) - xa).norm();
      const double rb = (reproject(b.camera_matrix, b.pose, *p) - xb).norm();
      if (ra <= limit && rb <= limit) found[n].push_back({p->head<2>(), p->z()});
    }
  });
  std::vector<HeightSample> out;
  for (auto& f : found) out.insert(out.end(), f.begin(), f.end());
  return out;
}

}  // namespace skystitch
