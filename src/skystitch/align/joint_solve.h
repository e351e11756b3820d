// Internal to align/: the joint least squares of global_alignment.h (joint_solve.cc), from the
// spanning-tree placement in `report` (state and pano_from_cam) to the solution.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "skystitch/align/global_alignment.h"

namespace skystitch::align_detail {

// The points a prior constrains: the image corners and its centre (last).
std::vector<Eigen::Vector2d> prior_points(const SourcePrior& p);

void solve_joint(const std::vector<SourcePrior>& priors, const std::vector<PairConstraint>& pairs,
                 const AlignOptions& options, AlignReport* report);

}  // namespace skystitch::align_detail
