#include "skystitch/sim/scenario.h"

#include <cmath>
#include <set>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/rotation.h"

namespace skystitch {
namespace {

SimulatorOptions calm_options() {
  SimulatorOptions o;
  o.motion = {0, 1, 0, 0, 0, 0};
  o.errors = {0, 30, 0, 0, 0, 0};
  o.photometric = {0, 0, 0};
  return o;
}

// Ground footprint corners of a frame, ENU.
std::vector<Eigen::Vector2d> footprint(const Scenario& s, const UavFrame& f) {
  const double w = s.intrinsics().width - 0.5, h = s.intrinsics().height - 0.5;
  std::vector<Eigen::Vector2d> out;
  for (const Eigen::Vector2d& px : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(w, -0.5), Eigen::Vector2d(w, h),
                                   Eigen::Vector2d(-0.5, h)}) {
    out.push_back(apply_homography(f.ground_from_cam, px));
  }
  return out;
}

TEST(Scenario, PaperDefaultsGiveATwoBySixGridWithEightyPercentOverlap) {
  const Scenario s(calm_options());
  ASSERT_EQ(s.uav_count(), 12);
  const Eigen::Vector2d fp = s.nominal_footprint_m();
  // 20 m altitude, f = 1356 px: 18.88 m x 15.10 m.
  EXPECT_NEAR(fp.x(), 1280.0 / 1356.0 * 20.0, 0.02);
  EXPECT_NEAR(fp.y(), 1024.0 / 1356.0 * 20.0, 0.02);
  // Left and right neighbours: east of each other by 20 % of the width; front row north of the back.
  EXPECT_NEAR(s.slot(1).x() - s.slot(0).x(), 0.2 * fp.x(), 1e-9);
  EXPECT_NEAR(s.slot(1).y(), s.slot(0).y(), 1e-9);
  EXPECT_NEAR(s.slot(0).y() - s.slot(6).y(), 0.2 * fp.y(), 1e-9);
  // The grid is centred on the reference.
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (int k = 0; k < 12; ++k) mean += s.slot(k) / 12.0;
  EXPECT_LT(mean.norm(), 1e-9);
  // Footprints of neighbours (level, calm) share 80 % of their width.
  const auto a = footprint(s, s.sample(0, 0)), b = footprint(s, s.sample(1, 0));
  const double shared = (a[1].x() - b[0].x()) / (a[1].x() - a[0].x());
  EXPECT_NEAR(shared, 0.8, 1e-6);
}

TEST(Scenario, CalmTelemetryEqualsTruthAndNadirHomographyIsExact) {
  const Scenario s(calm_options());
  const UavFrame f = s.sample(3, 17);
  EXPECT_EQ(f.t_us, 1767225600000000LL + 17 * 50000);
  const Eigen::Vector3d reported =
      s.enu().enu_from_geodetic({f.telemetry.lat_deg, f.telemetry.lon_deg, f.telemetry.alt_agl_m});
  EXPECT_LT((reported.head<2>() - f.position.head<2>()).norm(), 1e-6);
  EXPECT_NEAR(f.telemetry.alt_agl_m, 20.0, 1e-12);
  EXPECT_NEAR(f.telemetry.attitude.yaw_deg, 0.0, 1e-12);
  // Level and north-facing: the image centre is straight below and image x points east.
  const double fx = s.intrinsics().camera_matrix(0, 0);
  const Eigen::Vector2d c = apply_homography(f.ground_from_cam, {639.5, 511.5});
  EXPECT_LT((c - s.slot(3)).norm(), 1e-9);
  const Eigen::Vector2d right = apply_homography(f.ground_from_cam, {639.5 + 100.0, 511.5});
  EXPECT_NEAR(right.x() - c.x(), 100.0 / fx * 20.0, 1e-9);
  EXPECT_NEAR(right.y() - c.y(), 0.0, 1e-9);
}

TEST(Scenario, HeadingRotatesTheFormationAndTheImages) {
  SimulatorOptions o = calm_options();
  o.formation.heading_deg = 90.0;  // all facing east: grid columns run north to south
  const Scenario s(o);
  const Eigen::Vector2d fp = s.nominal_footprint_m();
  EXPECT_NEAR(s.slot(1).y() - s.slot(0).y(), -0.2 * fp.x(), 1e-9);  // right of an east-facing UAV is south
  const UavFrame f = s.sample(0, 0);
  // Image top (smaller v) is toward the nose: east.
  const Eigen::Vector2d up = apply_homography(f.ground_from_cam, {639.5, 0.0});
  EXPECT_GT(up.x() - s.slot(0).x(), 5.0);
}

TEST(Scenario, PathModeFliesAStraightLineAtTheGivenSpeed) {
  SimulatorOptions o = calm_options();
  o.formation.path = true;
  o.formation.speed_mps = 4.0;
  o.formation.path_heading_deg = 90.0;
  o.seconds = 5.0;
  const Scenario s(o);
  ASSERT_EQ(s.uav_count(), 1);
  const UavFrame first = s.sample(0, 0), last = s.sample(0, 99);
  EXPECT_NEAR(last.position.x() - first.position.x(), 4.0 * 99 / 20.0, 1e-9);
  EXPECT_NEAR(last.position.y() - first.position.y(), 0.0, 1e-9);
  EXPECT_NEAR(first.attitude.yaw_deg, 90.0, 1e-9);
  // The line is centred on the reference.
  EXPECT_NEAR(s.sample(0, 50).position.x(), 0.0, 1e-9);
}

TEST(Scenario, DeterministicPerSeedAndOffsetsBounded) {
  SimulatorOptions o;
  o.errors.time_offset_ms = 20.0;
  const Scenario a(o), b(o);
  o.seed = 2;
  const Scenario c(o);
  const UavFrame fa = a.sample(5, 40), fb = b.sample(5, 40), fc = c.sample(5, 40);
  EXPECT_EQ(fa.t_us, fb.t_us);
  EXPECT_EQ(fa.ground_from_cam, fb.ground_from_cam);
  EXPECT_EQ(fa.telemetry.lat_deg, fb.telemetry.lat_deg);
  EXPECT_NE(fa.ground_from_cam, fc.ground_from_cam);
  std::set<int64_t> offsets;
  for (int k = 0; k < a.uav_count(); ++k) {
    EXPECT_LE(std::abs(a.time_offset_us(k)), 20000);
    offsets.insert(a.time_offset_us(k));
    // The offset moves the capture time of every frame of that UAV.
    EXPECT_EQ(a.sample(k, 7).t_us, a.nominal_t_us(7) + a.time_offset_us(k));
  }
  EXPECT_GT(offsets.size(), 6u);
}

TEST(Scenario, RejectsBadOptionsByName) {
  SimulatorOptions o;
  o.formation.overlap = 1.0;
  o.camera.width = 1279;
  o.errors.gps_error_m = std::nan("");
  const OptionProblems problems = o.check();
  ASSERT_EQ(problems.list().size(), 3u) << problems.message();
  EXPECT_EQ(problems.list()[0].text(), "formation.overlap = 1: must be in [0, 1)");
  EXPECT_EQ(problems.list()[1].text(), "camera.width = 1279: must be even and in [16, 8192]");
  EXPECT_EQ(problems.list()[2].text(), "errors.gps_error_m = nan: must be in [0, 100]");
  EXPECT_TRUE(SimulatorOptions().check());
}

}  // namespace
}  // namespace skystitch
