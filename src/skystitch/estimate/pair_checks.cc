#include "skystitch/estimate/pair_checks.h"

#include "skystitch/geometry/orthorectify.h"

namespace skystitch {

PairRejection check_support(int matches, bool ransac_success, int inliers, const PairCheckOptions& o) {
  if (!ransac_success) return matches < 4 ? PairRejection::kFewMatches : PairRejection::kRansacFailed;
  return inliers < o.min_inliers ? PairRejection::kFewInliers : PairRejection::kNone;
}

PairRejection check_tilt(const Eigen::Matrix3d& b_from_a, const Eigen::Matrix3d& camera_matrix_a,
                         const Eigen::Matrix3d& enu_from_cam_a, const Eigen::Matrix3d& camera_matrix_b,
                         const Eigen::Matrix3d& enu_from_cam_b, const PairCheckOptions& o, double* tilt_deg) {
  *tilt_deg = orthorectified_tilt_deg(b_from_a, camera_matrix_a, enu_from_cam_a, camera_matrix_b, enu_from_cam_b);
  return *tilt_deg <= o.max_tilt_deg ? PairRejection::kNone : PairRejection::kTilt;
}

}  // namespace skystitch
