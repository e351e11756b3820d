// The map's least squares (issue 15): every keyframe's camera pose and the ground points its
// matches see, fitted to the matches' image positions (reprojection error, Cauchy loss) and to
// what the telemetry says of each pose (GPS position, altitude, attitude) as priors, solved with
// Ceres (sparse Schur complement). Incremental use: only the poses marked variable move; a tie
// whose frames are all fixed is left out, so that a window over the newest keyframes costs the
// same however large the map has grown.
//
// Frames: poses are ENU (camera centre, metres; rotation enu_from_cam as an angle-axis vector);
// image points are undistorted pixels (conventions.h); ground points are ENU metres, with a weak
// prior that their height is the ground's (z = 0) within relief_sigma_m.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "skystitch/geometry/camera.h"
#include "skystitch/util/options.h"

namespace skystitch {

struct MapPose {
  std::array<double, 6> p{0, 0, 0, 0, 0, 0};  // centre E, N, U; enu_from_cam angle-axis
  Eigen::Vector3d centre() const { return {p[0], p[1], p[2]}; }
  Eigen::Matrix3d enu_from_cam() const;
  CameraPose camera_pose() const { return {centre(), enu_from_cam()}; }
  static MapPose from(const CameraPose& pose);
};

// What the telemetry says of one pose; each part is used only when its flag is set.
struct PosePrior {
  bool horizontal = false;  // GPS: centre's E, N
  Eigen::Vector2d en = Eigen::Vector2d::Zero();
  double sigma_horizontal_m = 3.0;
  bool altitude = false;  // barometer or rangefinder: centre's U above the ground
  double up_m = 0.0;
  double sigma_altitude_m = 0.5;
  bool attitude = false;  // the flight controller's (and gimbal's) orientation
  Eigen::Matrix3d enu_from_cam = Eigen::Matrix3d::Identity();
  double sigma_tilt_deg = 1.5;  // about the camera's x and y axes
  double sigma_yaw_deg = 5.0;   // about its optical axis
  // Without an attitude: the optical axis is held near straight down within this (0: not held).
  double nadir_sigma_deg = 0.0;
};

// Matches between keyframes i and j: xi[k] in i and xj[k] in j see ground point points[k].
// A point carried over from an earlier tie of j (same_as[k] = {tie, point} of it, its xj[k] that
// tie's observation in j) is that tie's point, not a new one: its xi[k] adds a third view of it,
// which is what ties the scale of consecutive pairs together (same_as empty or {-1, -1}: its own).
struct TiePoints {
  int i = 0;
  int j = 0;
  std::vector<Eigen::Vector2d> xi, xj;
  std::vector<std::array<double, 3>> points;  // ENU; started where xi's ray meets the ground
  std::vector<std::array<int, 2>> same_as;
  // Points the solve leaves out: their reprojection stayed far off their tie's after a solve (a
  // false match or a track gone astray; Mapper::reject_outliers). Empty: none.
  std::vector<uint8_t> rejected;
  bool carried(size_t k) const { return k < same_as.size() && same_as[k][0] >= 0; }
  bool is_rejected(size_t k) const { return k < rejected.size() && rejected[k] != 0; }
};

struct PoseGraphOptions {
  double pixel_sigma = 1.0;     // how well a match is measured (px)
  double robust_sigmas = 2.0;   // Cauchy scale, in pixel_sigma: matches beyond it lose their pull
  double relief_sigma_m = 3.0;  // how far a ground point may lie above or below z = 0
  int max_iterations = 30;
  // A solve stops once an iteration lowers the cost by less than this share of it (Ceres's
  // function_tolerance).
  double function_tolerance = 1e-6;
  int threads = 1;
  // The most memory the solve's problem may take (0: no bound). Beyond it, the solve over the poses
  // takes an equal share of every tie's points (counted, about 12 or more each) and the points it left out
  // are then fitted under the solved poses, in independent batches within the bound.
  int64_t max_memory_bytes = 0;
  // Whether the points max_memory_bytes left out are then fitted under the solved poses. Not: each
  // is put where its two rays pass closest under them (rays_meet), much cheaper (Mapper::relax).
  bool fit_left_out = true;
  OptionProblems check() const;
};

// What one view of a point (a reprojection residual) costs a solve: Ceres's residual block and cost
// function, its Jacobian and its share of the Schur complement (bytes). Measured as the memory the
// final solve of bench/map_cost.sh's survey added at its peak over its views: 880 MB over 833 345
// views (1107 a view) with at most 100 carried points a tie, 594 MB over 639 742 (974) with all of
// them; a view of a point seen twice costs more than one of a point seen many times.
constexpr int64_t kSolveBytesPerView = 1150;

struct PoseGraphReport {
  bool converged = false;
  int iterations = 0;
  int residuals = 0;
  int64_t views = 0;        // of ground points in the solve over the poses
  int64_t views_after = 0;  // of the points max_memory_bytes left out of it, fitted afterwards
  double rms_px = 0.0;      // of the ties' reprojection errors after the solve
  double seconds = 0.0;
};

// The starting ground point of a match: where pixel x of a camera meets the plane z = 0 (its
// height 0 when the ray is parallel to the ground).
std::array<double, 3> ground_point(const Eigen::Matrix3d& camera_matrix, const MapPose& pose,
                                   const Eigen::Vector2d& x);

// Where the ray of pixel x_a of camera a (K k_a) and that of x_b of camera b pass closest (their
// midpoint); nullopt where they meet behind a camera or cross at an angle whose sine squared is
// min_sin2 or less.
std::optional<Eigen::Vector3d> rays_meet(const Eigen::Matrix3d& k_a, const MapPose& a,
                                         const Eigen::Vector2d& x_a, const Eigen::Matrix3d& k_b,
                                         const MapPose& b, const Eigen::Vector2d& x_b, double min_sin2);

// Pixel of ENU point `point` in a camera (nonsense behind it; the solve's residuals are guarded).
Eigen::Vector2d reproject(const Eigen::Matrix3d& camera_matrix, const MapPose& pose,
                          const Eigen::Vector3d& point);

// Moves poses[k] with variable[k], and the points of the ties named in `use` (indices into *ties)
// that touch a variable pose; rejected points (and carried points whose root is rejected) are left
// out. camera_matrix[k]: keyframe k's K (pixel_from_cam). A pose not
// variable stays as it is; a variable pose without a prior must be tied to a fixed one (gauge).
PoseGraphReport solve_pose_graph(std::vector<MapPose>* poses, const std::vector<PosePrior>& priors,
                                 const std::vector<Eigen::Matrix3d>& camera_matrix,
                                 const std::vector<bool>& variable, std::vector<TiePoints>* ties,
                                 const std::vector<size_t>& use, const PoseGraphOptions& options);

}  // namespace skystitch
