// Homography solvers. Naming: x_dst ~ H * x_src, H called dst_from_src (conventions.h).
#pragma once

#include <array>
#include <optional>
#include <vector>

#include <Eigen/Core>

namespace skystitch {

// The exact homography through four correspondences, in closed form through the unit square (no
// SVD nor elimination, as SkyStitch's GPU RANSAC wants). Returns false for degenerate samples
// (three collinear points, repeated points) or a homography with h22 near 0.
bool solve_homography_4pt(const std::array<Eigen::Vector2d, 4>& src, const std::array<Eigen::Vector2d, 4>& dst,
                          Eigen::Matrix3d* dst_from_src);

// Least squares through n >= 4 correspondences: the normalised DLT (Hartley: both point sets moved
// to their centroid and scaled to mean distance sqrt(2)), algebraic error, then `gauss_newton_steps`
// steps minimising the squared transfer error |H src - dst|^2 in dst pixels. nullopt when degenerate.
std::optional<Eigen::Matrix3d> solve_homography_least_squares(const std::vector<Eigen::Vector2d>& src,
                                                              const std::vector<Eigen::Vector2d>& dst,
                                                              int gauss_newton_steps = 3);

// Gauss-Newton on the transfer error only, from an initial dst_from_src (8 parameters, h22 fixed).
Eigen::Matrix3d refine_homography_gauss_newton(const std::vector<Eigen::Vector2d>& src,
                                               const std::vector<Eigen::Vector2d>& dst,
                                               const Eigen::Matrix3d& dst_from_src, int steps);

}  // namespace skystitch
