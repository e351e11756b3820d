#include "skystitch/estimate/pair_checks.h"

#include <limits>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/rotation.h"

namespace skystitch {
namespace {

TEST(PairChecks, SupportNamesWhatWasMissing) {
  const PairCheckOptions o;  // min_inliers 30
  EXPECT_EQ(check_support(3, false, 0, o), PairRejection::kFewMatches);
  EXPECT_EQ(check_support(200, false, 0, o), PairRejection::kRansacFailed);
  EXPECT_EQ(check_support(200, true, 29, o), PairRejection::kFewInliers);
  EXPECT_EQ(check_support(200, true, 30, o), PairRejection::kNone);
  EXPECT_STREQ(pair_rejection_name(PairRejection::kNone), "ok");
  EXPECT_STREQ(pair_rejection_name(PairRejection::kFewInliers), "few_inliers");
  EXPECT_STREQ(pair_rejection_name(PairRejection::kTilt), "tilt");
}

TEST(PairChecks, TiltAcceptsTheTrueHomographyAndRejectsAWrongOne) {
  const Eigen::Matrix3d k = intrinsics_from_diagonal_fov(1280, 1024, 62.3).camera_matrix;
  CameraPose a, b;
  a.position = {0, 0, 20};
  b.position = {7, -1, 19.5};
  a.enu_from_cam = enu_from_camera({1.5, -2.0, 5.0}, default_body_from_camera());
  b.enu_from_cam = enu_from_camera({-1.0, 1.0, 8.0}, default_body_from_camera());
  const Eigen::Matrix3d truth = ground_from_cam(k, b).inverse() * ground_from_cam(k, a);
  PairCheckOptions o;
  double tilt = -1;
  EXPECT_EQ(check_tilt(truth, k, a.enu_from_cam, k, b.enu_from_cam, o, &tilt), PairRejection::kNone);
  EXPECT_LT(tilt, 1e-6);
  Eigen::Matrix3d wrong = truth;
  wrong(2, 0) += 3e-4;  // a projective part no view of flat ground from above has
  EXPECT_EQ(check_tilt(wrong, k, a.enu_from_cam, k, b.enu_from_cam, o, &tilt), PairRejection::kTilt);
  EXPECT_GT(tilt, o.max_tilt_deg);
  o.max_tilt_deg = tilt + 1;  // the limit is the option's
  EXPECT_EQ(check_tilt(wrong, k, a.enu_from_cam, k, b.enu_from_cam, o, &tilt), PairRejection::kNone);
  Eigen::Matrix3d broken = truth;
  broken(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(check_tilt(broken, k, a.enu_from_cam, k, b.enu_from_cam, o, &tilt), PairRejection::kTilt);
}

TEST(PairChecks, OptionsNameTheField) {
  PairCheckOptions o;
  o.min_inliers = 2;
  EXPECT_EQ(o.check().message(), "min_inliers = 2: must be >= 4");
}

}  // namespace
}  // namespace skystitch
