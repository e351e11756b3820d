// Homography helpers. Naming: x_dst ~ H * x_src, H called dst_from_src (conventions.h).
#pragma once

#include <vector>

#include <Eigen/Core>

namespace skystitch {

// Maps a point through dst_from_src.
Eigen::Vector2d apply_homography(const Eigen::Matrix3d& dst_from_src, const Eigen::Vector2d& src);

// Scales a homography so that h(2,2) = 1, or to unit Frobenius norm when h(2,2) is nearly zero.
Eigen::Matrix3d normalize_homography(const Eigen::Matrix3d& h);

// The 2x2 Jacobian d(dst)/d(src) of dst_from_src at `src`.
Eigen::Matrix2d homography_jacobian(const Eigen::Matrix3d& dst_from_src, const Eigen::Vector2d& src);

// The similarity (scale, rotation, shift) that best maps `from` onto `to` in least squares (the
// same number of points); false when there are fewer than two or they all lie at one place.
bool fit_similarity(const std::vector<Eigen::Vector2d>& from, const std::vector<Eigen::Vector2d>& to,
                    Eigen::Matrix3d* to_from_from);

}  // namespace skystitch
