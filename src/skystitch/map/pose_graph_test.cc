#include "skystitch/map/pose_graph.h"

#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "skystitch/geometry/rotation.h"
#include "skystitch/sensor/telemetry.h"

namespace skystitch {
namespace {

// Five nadir cameras along a line 20 m up, each pair of neighbours sharing ground points.
struct Strip {
  Eigen::Matrix3d k;
  std::vector<MapPose> truth;
  std::vector<TiePoints> ties;
};

Strip make_strip(double outlier_share, uint64_t seed) {
  Strip s;
  s.k << 1000, 0, 640, 0, 1000, 512, 0, 0, 1;
  for (int c = 0; c < 5; ++c) {
    CameraPose pose;
    pose.position = {4.0 * c, 0.3 * std::sin(c), 20.0 + 0.2 * c};
    pose.enu_from_cam =
        enu_from_camera(Attitude{1.0 * (c % 2), -0.5 * c, 90.0 + c}, default_body_from_camera());
    s.truth.push_back(MapPose::from(pose));
  }
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.3);
  for (int c = 0; c + 1 < 5; ++c) {
    TiePoints t;
    t.i = c + 1;
    t.j = c;
    while (t.xi.size() < 80) {  // spread over the whole overlap
      const Eigen::Vector3d g(4.0 * c + 2.0 + 24.0 * (u(rng) - 0.5), 20.0 * (u(rng) - 0.5),
                              0.5 * (u(rng) - 0.5));
      Eigen::Vector2d xi = reproject(s.k, s.truth[static_cast<size_t>(t.i)], g);
      Eigen::Vector2d xj = reproject(s.k, s.truth[static_cast<size_t>(t.j)], g);
      auto inside = [](const Eigen::Vector2d& x) {
        return x.x() > 0 && x.x() < 1279 && x.y() > 0 && x.y() < 1023;
      };
      if (!inside(xi) || !inside(xj)) continue;
      xi += Eigen::Vector2d(noise(rng), noise(rng));
      xj += Eigen::Vector2d(noise(rng), noise(rng));
      if (u(rng) < outlier_share) {  // what RANSAC's threshold lets through: a few px, any direction
        const double a = 6.283185307 * u(rng), r = 3.0 + 5.0 * u(rng);
        xi += r * Eigen::Vector2d(std::cos(a), std::sin(a));
      }
      t.xi.push_back(xi);
      t.xj.push_back(xj);
    }
    s.ties.push_back(std::move(t));
  }
  return s;
}

// The centre error (m) and rotation error (deg) of a pose against the truth.
double centre_error(const MapPose& a, const MapPose& b) { return (a.centre() - b.centre()).norm(); }
// What the map draws: the largest distance between where the two poses put the image's corners
// and centre on the ground (m). A nadir camera's tilt and position trade against each other with
// little change to its image, so this, not the pose itself, is what ties pin down.
double footprint_error(const Eigen::Matrix3d& k, const MapPose& a, const MapPose& b) {
  double worst = 0.0;
  for (const Eigen::Vector2d& x : {Eigen::Vector2d(0, 0), Eigen::Vector2d(1279, 0), Eigen::Vector2d(0, 1023),
                                   Eigen::Vector2d(1279, 1023), Eigen::Vector2d(640, 512)}) {
    const std::array<double, 3> ga = ground_point(k, a, x), gb = ground_point(k, b, x);
    worst = std::max(worst, std::hypot(ga[0] - gb[0], ga[1] - gb[1]));
  }
  return worst;
}
double rotation_error_deg(const MapPose& a, const MapPose& b) {
  const Eigen::Matrix3d d = a.enu_from_cam().transpose() * b.enu_from_cam();
  return std::acos(std::clamp((d.trace() - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / 3.14159265358979;
}

// Poses started 1 m and 2 degrees off, with the first held and the simulator's telemetry errors as
// priors on the rest, come back to the truth through the ties, 10 % of them a few pixels off (the
// Cauchy loss): their footprints within 5 cm, 2.5 pixels of 2 cm at the image corners (they
// started 1 m off); the held pose and the poses outside a solve do not move.
TEST(PoseGraph, RecoversAStripFromItsTiesAndHoldsFixedPoses) {
  Strip s = make_strip(0.1, 7);
  std::vector<MapPose> poses = s.truth;
  std::vector<PosePrior> priors(5);
  for (size_t c = 1; c < 5; ++c) {
    poses[c].p[0] += 1.0;
    poses[c].p[1] -= 0.7;
    poses[c].p[2] += 0.5;
    poses[c].p[5] += 2.0 * 3.14159265358979 / 180.0;
    // Telemetry as the simulator's: altitude 0.2 m off, attitude 0.3 degrees.
    priors[c].altitude = true;
    priors[c].up_m = s.truth[c].p[2] + 0.2;
    priors[c].attitude = true;
    priors[c].enu_from_cam =
        s.truth[c].enu_from_cam() *
        Eigen::AngleAxisd(0.3 * 3.14159265358979 / 180.0, Eigen::Vector3d(1, 1, 0).normalized())
            .toRotationMatrix();
  }
  for (TiePoints& t : s.ties) {
    for (const Eigen::Vector2d& x : t.xj)
      t.points.push_back(ground_point(s.k, poses[static_cast<size_t>(t.j)], x));
  }
  const std::vector<Eigen::Matrix3d> k(5, s.k);
  std::vector<bool> variable = {false, true, true, true, true};
  const MapPose held = poses[0];
  const PoseGraphReport r =
      solve_pose_graph(&poses, priors, k, variable, &s.ties, {0, 1, 2, 3}, PoseGraphOptions{});
  EXPECT_EQ(poses[0].p, held.p);
  for (size_t c = 1; c < 5; ++c) {
    EXPECT_LT(footprint_error(s.k, poses[c], s.truth[c]), 0.05) << "camera " << c;
    EXPECT_LT(centre_error(poses[c], s.truth[c]), 0.5) << "camera " << c;
  }
  EXPECT_EQ(r.residuals, 4 * 80 * 5);

  // Only the last pose variable, with one tie: the others stay exactly as they are.
  std::vector<MapPose> moved = poses;
  moved[4].p[0] += 0.5;
  const std::vector<MapPose> before = moved;
  solve_pose_graph(&moved, priors, k, {false, false, false, false, true}, &s.ties, {3}, PoseGraphOptions{});
  for (size_t c = 0; c < 4; ++c) EXPECT_EQ(moved[c].p, before[c].p);
  EXPECT_LT(footprint_error(s.k, moved[4], s.truth[4]), 0.05);
}

// A GPS prior alone places a pose at its fix; an attitude prior alone turns it to the reported
// orientation; the nadir prior tilts a camera back to straight down, its heading within the few
// degrees that undoing a tilt turns it.
TEST(PoseGraph, PriorsPullOnTheirOwnParts) {
  CameraPose start;
  start.position = {5, 5, 30};
  start.enu_from_cam = enu_from_camera(Attitude{4.0, -3.0, 30.0}, default_body_from_camera());
  std::vector<MapPose> poses = {MapPose::from(start)};
  PosePrior p;
  p.horizontal = true;
  p.en = {1.0, -2.0};
  p.attitude = true;
  p.enu_from_cam = enu_from_camera(Attitude{0.0, 0.0, 45.0}, default_body_from_camera());
  std::vector<TiePoints> none;
  solve_pose_graph(&poses, {p}, {Eigen::Matrix3d::Identity()}, {true}, &none, {}, PoseGraphOptions{});
  EXPECT_NEAR(poses[0].p[0], 1.0, 1e-6);
  EXPECT_NEAR(poses[0].p[1], -2.0, 1e-6);
  EXPECT_NEAR(poses[0].p[2], 30.0, 1e-9);  // no altitude prior: untouched
  EXPECT_LT(rotation_error_deg(poses[0], MapPose::from({poses[0].centre(), p.enu_from_cam})), 1e-4);

  // A survey camera on a gimbal pointing straight down (DJI's EXIF: gimbal pitch -89.9, yaw 45):
  // the Euler angles are near their singularity, the rotation is not.
  TelemetrySample t;
  t.gimbal.mode = GimbalMode::kAbsolute;
  t.gimbal.pitch_deg = -89.9;
  t.gimbal.yaw_deg = 45.0;
  p.enu_from_cam = camera_orientation(t, default_body_from_camera());
  poses = {MapPose::from(start)};
  solve_pose_graph(&poses, {p}, {Eigen::Matrix3d::Identity()}, {true}, &none, {}, PoseGraphOptions{});
  EXPECT_LT(rotation_error_deg(poses[0], MapPose::from({poses[0].centre(), p.enu_from_cam})), 1e-4);

  PosePrior nadir;
  nadir.nadir_sigma_deg = 2.0;
  poses = {MapPose::from(start)};
  solve_pose_graph(&poses, {nadir}, {Eigen::Matrix3d::Identity()}, {true}, &none, {}, PoseGraphOptions{});
  const Eigen::Vector3d axis = poses[0].enu_from_cam() * Eigen::Vector3d::UnitZ();
  EXPECT_NEAR(axis.z(), -1.0, 1e-8);
  const Eigen::Vector3d right = poses[0].enu_from_cam() * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(std::atan2(-right.y(), right.x()) * 180 / 3.14159265358979, 30.0, 3.0);
}

// A strip whose cameras 1-4 start 1 m east and 0.5 m high, each with an altitude prior; its ties'
// points start where their rays from j meet the ground.
struct OffStrip {
  Strip s = make_strip(0.1, 11);
  std::vector<MapPose> poses = s.truth;
  std::vector<PosePrior> priors = std::vector<PosePrior>(5);
  std::vector<Eigen::Matrix3d> k = std::vector<Eigen::Matrix3d>(5, s.k);
  static constexpr int64_t kViews = 4 * 80 * 2;
  OffStrip() {
    for (size_t c = 1; c < 5; ++c) {
      poses[c].p[0] += 1.0;
      poses[c].p[2] += 0.5;
      priors[c].altitude = true;
      priors[c].up_m = s.truth[c].p[2];
    }
    for (TiePoints& t : s.ties)
      for (const Eigen::Vector2d& x : t.xj)
        t.points.push_back(ground_point(s.k, poses[static_cast<size_t>(t.j)], x));
  }
  // Solved within a bound of a quarter of the views.
  PoseGraphReport solve(bool fit_left_out) {
    PoseGraphOptions o;
    o.max_memory_bytes = kViews / 4 * kSolveBytesPerView;
    o.fit_left_out = fit_left_out;
    return solve_pose_graph(&poses, priors, k, {false, true, true, true, true}, &s.ties, {0, 1, 2, 3}, o);
  }
  // Points within 2 px of both their views.
  int64_t close_points() const {
    int64_t close = 0;
    for (const TiePoints& t : s.ties) {
      for (size_t m = 0; m < t.points.size(); ++m) {
        const Eigen::Vector3d x(t.points[m][0], t.points[m][1], t.points[m][2]);
        const double e = std::max((reproject(s.k, poses[static_cast<size_t>(t.i)], x) - t.xi[m]).norm(),
                                  (reproject(s.k, poses[static_cast<size_t>(t.j)], x) - t.xj[m]).norm());
        close += e < 2.0;
      }
    }
    return close;
  }
};

// A memory bound that holds a quarter of the views: the solve over the poses takes at most that
// (an equal share of each tie's points) and still recovers the footprints (within 15 cm, where all
// the points give 3 cm: a quarter of them measure less); every point it left out is fitted
// afterwards under the solved poses (a point left where it started, 1 m off, reprojects tens of
// pixels off).
TEST(PoseGraph, AMemoryBoundSolvesOnAShareOfThePointsAndFitsTheRestAfter) {
  OffStrip strip;
  const PoseGraphReport r = strip.solve(true);
  EXPECT_LE(r.views, OffStrip::kViews / 4);
  EXPECT_GE(r.views, OffStrip::kViews / 8);
  EXPECT_EQ(r.views + r.views_after, OffStrip::kViews);
  for (size_t c = 1; c < 5; ++c)
    EXPECT_LT(footprint_error(strip.s.k, strip.poses[c], strip.s.truth[c]), 0.15) << "camera " << c;
  EXPECT_GE(strip.close_points(), 4 * 80 * 85 / 100);  // 10 % of the matches are a few px off
}

// Told not to fit them (Mapper::relax), the solve puts each point it left out where its rays meet
// under the solved poses: as close to its views as the fitted ones (left where they started, 1 m
// off, three quarters of them would reproject tens of pixels off), with no fit after.
TEST(PoseGraph, AMemoryBoundCanPutThePointsItLeftOutWhereTheirRaysMeet) {
  OffStrip strip;
  const PoseGraphReport r = strip.solve(false);
  EXPECT_EQ(r.views_after, 0);
  EXPECT_LE(r.views, OffStrip::kViews / 4);
  for (size_t c = 1; c < 5; ++c)
    EXPECT_LT(footprint_error(strip.s.k, strip.poses[c], strip.s.truth[c]), 0.15) << "camera " << c;
  EXPECT_GE(strip.close_points(), 4 * 80 * 85 / 100);
}

}  // namespace
}  // namespace skystitch
