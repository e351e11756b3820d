// Points of one keyframe found again in another by Lucas-Kanade (point_tracks.cc): shared by the
// ties' refinement and the dense parallax heights (mapper_dense.cc).
#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace skystitch {

// Points of `from` found again in `to` (to_from_from: the pair's homography): `to` warped onto
// `from`, so that only the relief's parallax and the points' own error are left between them, then
// a pyramidal Lucas-Kanade there and back; nullopt where the track fails, comes back more than
// 0.25 px off, moves more than max_shift_px or ends within 10 px of the border. Greyscale images.
std::vector<std::optional<Eigen::Vector2d>> track_points(const cv::Mat& from, const cv::Mat& to,
                                                         const Eigen::Matrix3d& to_from_from,
                                                         const std::vector<Eigen::Vector2d>& points,
                                                         double max_shift_px);

}  // namespace skystitch
