#include "skystitch/sim/scenario.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <utility>
#include <numbers>
#include <random>

#include "skystitch/geometry/rotation.h"
#include "skystitch/util/units.h"

namespace skystitch {

namespace {


// Fixed correlation times of the disturbances that have no option of their own (docs/SIMULATOR.md).
constexpr double kYawWanderTauS = 5.0;
constexpr double kPositionWanderTauS = 4.0;
constexpr double kLateralDriftTauS = 6.0;
constexpr double kAltitudeNoiseTauS = 1.0;
constexpr double kAttitudeNoiseTauS = 3.0;
constexpr double kYawNoiseTauS = 10.0;

// Stream numbers for mix_seed: one per random quantity, stable across versions.
enum Stream : uint64_t {
  kRoll = 1, kPitch, kYaw, kEast, kNorth, kUp, kLateral,
  kGpsEast, kGpsNorth, kAltError, kRollError, kPitchError, kYawError, kCameraDraws, kWhite
};

// The white errors of one frame: east, north, altitude, roll, pitch, yaw, each N(0, 1), from the
// UAV's seed and the frame alone (any frame can be drawn on its own, in any order).
std::array<double, 6> white_draws(uint64_t white_seed, int64_t frame) {
  std::mt19937_64 rng(mix_seed(white_seed, static_cast<uint64_t>(frame), 0, 0));
  std::normal_distribution<double> normal(0.0, 1.0);
  std::array<double, 6> d;
  for (double& v : d) v = normal(rng);
  return d;
}

// Unit vectors on the ground of "forward" and "right" for a heading (clockwise from north).
Eigen::Vector2d forward_of(double heading_deg) {
  return {std::sin(heading_deg * kDegToRad), std::cos(heading_deg * kDegToRad)};
}
Eigen::Vector2d right_of(double heading_deg) {
  return {std::cos(heading_deg * kDegToRad), -std::sin(heading_deg * kDegToRad)};
}

// UAV `uav`'s plan in path mode, centred on the reference.
FlightPlan flight_plan(const SimulatorOptions& o, const Eigen::Vector2d& footprint, int uav) {
  const FormationOptions& f = o.formation;
  const double distance = f.speed_mps * o.seconds;
  FlightPlan plan;
  plan.altitude_m = f.altitude_m;
  double heading = f.path_heading_deg;
  if (f.path_shape == PathShape::kCross && uav == 1) {
    heading += 90.0;
    plan.altitude_m += f.cross_separation_m;
  }
  const Eigen::Vector2d fwd = forward_of(heading), right = right_of(heading);
  if (f.path_shape != PathShape::kLawnmower) {
    plan.waypoints = {-0.5 * distance * fwd, 0.5 * distance * fwd};
    return plan;
  }
  // Legs alternate in direction, left to right; the transits between them are part of the distance.
  const double spacing = lawnmower_spacing_m(f, footprint);
  const double leg = (distance - (f.strips - 1) * spacing) / f.strips;
  for (int k = 0; k < f.strips; ++k) {
    const Eigen::Vector2d side = (k - 0.5 * (f.strips - 1)) * spacing * right;
    const double dir = k % 2 == 0 ? 1.0 : -1.0;
    plan.waypoints.push_back(side - dir * 0.5 * leg * fwd);
    plan.waypoints.push_back(side + dir * 0.5 * leg * fwd);
  }
  return plan;
}

// The length of each lawnmower leg (positive for any other shape).
double lawnmower_leg_m(const SimulatorOptions& o) {
  const FormationOptions& f = o.formation;
  if (!f.path || f.path_shape != PathShape::kLawnmower) return 1.0;
  const CameraIntrinsics k =
      intrinsics_from_diagonal_fov(o.camera.width, o.camera.height, o.camera.diagonal_fov_deg);
  const Eigen::Vector2d footprint(k.width / k.camera_matrix(0, 0) * f.altitude_m,
                                  k.height / k.camera_matrix(0, 0) * f.altitude_m);
  return (f.speed_mps * o.seconds - (f.strips - 1) * lawnmower_spacing_m(f, footprint)) / f.strips;
}

}  // namespace

double lawnmower_spacing_m(const FormationOptions& f, const Eigen::Vector2d& footprint) {
  return f.strip_spacing_m > 0 ? f.strip_spacing_m : 0.4 * footprint.x();
}

OptionProblems FormationOptions::check() const {
  return OptionProblems()
      .in_range("rows", rows, 1, 16)
      .in_range("cols", cols, 1, 16)
      .require(overlap >= 0.0 && overlap < 1.0, "overlap", overlap, "must be in [0, 1)")
      .in_range("altitude_m", altitude_m, 1.0, 2000.0)
      .require(std::isfinite(heading_deg), "heading_deg", heading_deg, "must be finite")
      .in_range("speed_mps", speed_mps, 0.0, 100.0)
      .require(std::isfinite(path_heading_deg), "path_heading_deg", path_heading_deg, "must be finite")
      .in_range("strips", strips, 1, 100)
      .in_range("strip_spacing_m", strip_spacing_m, 0.0, 10000.0)
      .in_range("cross_separation_m", cross_separation_m, 0.0, 1000.0);
}

double FlightPlan::length_m() const {
  double length = 0.0;
  for (size_t k = 1; k < waypoints.size(); ++k) length += (waypoints[k] - waypoints[k - 1]).norm();
  return length;
}

Eigen::Vector2d FlightPlan::point_at(double s) const {
  if (waypoints.empty()) return Eigen::Vector2d::Zero();
  for (size_t k = 1; k < waypoints.size(); ++k) {
    const Eigen::Vector2d leg = waypoints[k] - waypoints[k - 1];
    const double n = leg.norm();
    if (s <= n || k + 1 == waypoints.size())
      return waypoints[k - 1] + leg * (n > 0 ? std::clamp(s, 0.0, n) / n : 0.0);
    s -= n;
  }
  return waypoints.back();
}

double FlightPlan::heading_at(double s) const {
  if (waypoints.size() < 2) return 0.0;
  auto heading_of = [&](size_t k) {  // of the leg ending at waypoint k
    const Eigen::Vector2d leg = waypoints[k] - waypoints[k - 1];
    return std::atan2(leg.x(), leg.y()) / kDegToRad;
  };
  double start = 0.0;
  for (size_t k = 1; k < waypoints.size(); ++k) {
    const double n = (waypoints[k] - waypoints[k - 1]).norm();
    const double into = s - start;
    if (into <= n || k + 1 == waypoints.size()) {
      double h = heading_of(k);
      // Within turn_m of a corner the heading turns halfway towards the other leg's (the other
      // half on the other side), so it is continuous along the plan.
      if (k + 1 < waypoints.size() && n - into < turn_m) {
        const double share = 0.5 * (1.0 - (n - into) / turn_m);
        h += share * wrap_degrees(heading_of(k + 1) - h);
      } else if (k > 1 && into < turn_m) {
        const double share = 0.5 * (1.0 - into / turn_m);
        h += share * wrap_degrees(heading_of(k - 1) - h);
      }
      return wrap_degrees(h);
    }
    start += n;
  }
  return heading_of(waypoints.size() - 1);
}

OptionProblems CameraSimOptions::check() const {
  return OptionProblems()
      .require(width >= 16 && width <= 8192 && width % 2 == 0, "width", width, "must be even and in [16, 8192]")
      .require(height >= 16 && height <= 8192 && height % 2 == 0, "height", height, "must be even and in [16, 8192]")
      .in_range("diagonal_fov_deg", diagonal_fov_deg, 5.0, 150.0)
      .in_range("supersample", supersample, 1, 8)
      .in_range("k1", k1, -1.0, 1.0)
      .in_range("k2", k2, -1.0, 1.0);
}

// `altitude_m`: the formation's, which bounds the altitude wander.
OptionProblems MotionOptions::check(double altitude_m) const {
  return OptionProblems()
      .in_range("wind_deg", wind_deg, 0.0, 20.0)
      .in_range("wind_tau_s", wind_tau_s, 0.05, 600.0)
      .in_range("yaw_wander_deg", yaw_wander_deg, 0.0, 45.0)
      .in_range("position_wander_m", position_wander_m, 0.0, 50.0)
      .require(altitude_wander_m >= 0 && altitude_wander_m <= 0.25 * altitude_m, "altitude_wander_m", altitude_wander_m,
               "must be in [0, a quarter of formation.altitude_m]")
      .in_range("lateral_drift_m", lateral_drift_m, 0.0, 50.0);
}

OptionProblems SensorErrorOptions::check() const {
  return OptionProblems()
      .in_range("gps_error_m", gps_error_m, 0.0, 100.0)
      .in_range("gps_tau_s", gps_tau_s, 0.1, 3600.0)
      .in_range("altitude_noise_m", altitude_noise_m, 0.0, 50.0)
      .in_range("attitude_noise_deg", attitude_noise_deg, 0.0, 20.0)
      .in_range("yaw_noise_deg", yaw_noise_deg, 0.0, 90.0)
      .in_range("time_offset_ms", time_offset_ms, 0.0, 10000.0)
      .in_range("gps_white_m", gps_white_m, 0.0, 100.0)
      .in_range("altitude_white_m", altitude_white_m, 0.0, 50.0)
      .in_range("attitude_white_deg", attitude_white_deg, 0.0, 20.0)
      .in_range("yaw_white_deg", yaw_white_deg, 0.0, 90.0);
}

OptionProblems PhotometricOptions::check() const {
  return OptionProblems()
      .in_range("exposure_spread", exposure_spread, 0.0, 0.5)
      .in_range("white_balance_spread", white_balance_spread, 0.0, 0.5)
      .in_range("noise_sigma", noise_sigma, 0.0, 50.0);
}

OptionProblems GroundOptions::check() const {
  return OptionProblems()
      .require(texture_gsd_m > 1e-4 && texture_gsd_m <= 10.0, "texture_gsd_m", texture_gsd_m,
               "must be in (0.0001, 10]")
      .in_range("repeat_m", repeat_m, 0.05, 1000.0)
      .in_range("objects", objects, 0, 100)
      .in_range("object_speed_mps", object_speed_mps, 0.0, 50.0)
      .in_range("relief.height_m", relief.height_m, 0.0, 100.0)
      .in_range("relief.scale_m", relief.scale_m, 1.0, 10000.0);
}

double RangefinderOptions::cone() const {
  if (cone_deg > 0.0) return cone_deg;
  return kind == RangefinderKind::kUltrasonic ? 30.0 : 2.0;
}
double RangefinderOptions::noise() const {
  if (noise_m >= 0.0) return noise_m;
  return kind == RangefinderKind::kUltrasonic ? 0.03 : 0.02;
}
double RangefinderOptions::max_range() const {
  if (max_range_m > 0.0) return max_range_m;
  return kind == RangefinderKind::kUltrasonic ? 7.0 : 40.0;
}
OptionProblems RangefinderOptions::check() const {
  return OptionProblems()
      .in_range("cone_deg", cone_deg, 0.0, 90.0)
      .require(noise_m < 0.0 || noise_m <= 10.0, "noise_m", noise_m, "must be at most 10 (negative: the kind's)")
      .in_range("max_range_m", max_range_m, 0.0, 10000.0);
}

OptionProblems FailureOptions::check() const {
  return OptionProblems()
      .in_range("bursts", bursts, 0, 1000)
      .in_range("burst_frames", burst_frames, 1, 1000)
      .in_range("blur_sigma_px", blur_sigma_px, 0.5, 100.0);
}

OptionProblems SimulatorOptions::check() const {
  return OptionProblems()
      .above_at_most("seconds", seconds, 0.0, 3600.0)
      .above_at_most("fps", fps, 0.0, 240.0)
      .in_range("reference.lat_deg", reference.lat_deg, -89.0, 89.0)
      .in_range("reference.lon_deg", reference.lon_deg, -180.0, 180.0)
      .require(std::isfinite(reference.alt_m), "reference.alt_m", reference.alt_m, "must be finite")
      .nested("formation", formation.check())
      .require(lawnmower_leg_m(*this) > 0.0, "formation.strips", formation.strips,
               "leave no distance for the legs: fly longer (seconds x speed) or space the strips closer")
      .nested("camera", camera.check())
      .nested("motion", motion.check(formation.altitude_m))
      .nested("errors", errors.check())
      .nested("photometric", photometric.check())
      .nested("ground", ground.check())
      .require(ground.relief.height_m <= formation.altitude_m, "ground.relief.height_m", ground.relief.height_m,
               "must be at most formation.altitude_m: the UAVs fly above the crests")
      .nested("rangefinder", rangefinder.check())
      .nested("failures", failures.check());
}

std::vector<FailureBurst> SimulatorOptions::failure_bursts() const {
  std::vector<FailureBurst> out;
  const int frames = frame_count();
  const int length = std::min(failures.burst_frames, frames);
  for (int k = 0; k < failures.bursts && frames > 0; ++k) {
    FailureBurst b;
    b.uav = static_cast<int>(mix_seed(seed, 0xFA11, static_cast<uint64_t>(k), 1) % static_cast<uint64_t>(uav_count()));
    b.first_frame = static_cast<int>(mix_seed(seed, 0xFA11, static_cast<uint64_t>(k), 2) %
                                     static_cast<uint64_t>(frames - length + 1));
    b.frames = length;
    out.push_back(b);
  }
  return out;
}

int SimulatorOptions::uav_count() const {
  if (!formation.path) return formation.rows * formation.cols;
  return formation.path_shape == PathShape::kCross ? 2 : 1;
}

int SimulatorOptions::frame_count() const { return std::max(1, static_cast<int>(std::lround(seconds * fps))); }

Scenario::Scenario(const SimulatorOptions& options)
    : options_(options),
      intrinsics_(intrinsics_from_diagonal_fov(options.camera.width, options.camera.height,
                                               options.camera.diagonal_fov_deg)),
      body_from_camera_(default_body_from_camera()),
      enu_(options.reference),
      terrain_(options.ground.relief, options.seed) {
  if (options.camera.k1 != 0.0 || options.camera.k2 != 0.0) intrinsics_.distortion = {options.camera.k1, options.camera.k2, 0, 0, 0};
  lens_ = std::make_shared<const LensDistortion>(intrinsics_);
  const FormationOptions& f = options.formation;
  const MotionOptions& m = options.motion;
  const SensorErrorOptions& e = options.errors;
  const PhotometricOptions& ph = options.photometric;
  const Eigen::Vector2d footprint = nominal_footprint_m();
  const uint64_t seed = options.seed;
  const int n = options.uav_count();
  uavs_.resize(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    UavModel& u = uavs_[static_cast<size_t>(k)];
    const uint64_t id = static_cast<uint64_t>(k);
    if (f.path) {
      u.slot = Eigen::Vector2d::Zero();
      u.plan = flight_plan(options, footprint, k);
    } else {
      // Row 0 is the front row, column 0 the left column; the grid is centred on the reference.
      const int row = k / f.cols, col = k % f.cols;
      const double dx = (1.0 - f.overlap) * footprint.x(), dy = (1.0 - f.overlap) * footprint.y();
      u.slot = (col - 0.5 * (f.cols - 1)) * dx * right_of(f.heading_deg) +
               (0.5 * (f.rows - 1) - row) * dy * forward_of(f.heading_deg);
    }
    u.roll = SmoothNoise(m.wind_deg, m.wind_tau_s, mix_seed(seed, id, kRoll));
    u.pitch = SmoothNoise(m.wind_deg, m.wind_tau_s, mix_seed(seed, id, kPitch));
    u.yaw = SmoothNoise(m.yaw_wander_deg, kYawWanderTauS, mix_seed(seed, id, kYaw));
    u.east = SmoothNoise(m.position_wander_m, kPositionWanderTauS, mix_seed(seed, id, kEast));
    u.north = SmoothNoise(m.position_wander_m, kPositionWanderTauS, mix_seed(seed, id, kNorth));
    u.up = SmoothNoise(m.altitude_wander_m, kPositionWanderTauS, mix_seed(seed, id, kUp));
    u.lateral = SmoothNoise(f.path ? m.lateral_drift_m : 0.0, kLateralDriftTauS, mix_seed(seed, id, kLateral));
    u.gps_east = SmoothNoise(e.gps_error_m, e.gps_tau_s, mix_seed(seed, id, kGpsEast));
    u.gps_north = SmoothNoise(e.gps_error_m, e.gps_tau_s, mix_seed(seed, id, kGpsNorth));
    u.alt_error = SmoothNoise(e.altitude_noise_m, kAltitudeNoiseTauS, mix_seed(seed, id, kAltError));
    u.roll_error = SmoothNoise(e.attitude_noise_deg, kAttitudeNoiseTauS, mix_seed(seed, id, kRollError));
    u.pitch_error = SmoothNoise(e.attitude_noise_deg, kAttitudeNoiseTauS, mix_seed(seed, id, kPitchError));
    u.yaw_error = SmoothNoise(e.yaw_noise_deg, kYawNoiseTauS, mix_seed(seed, id, kYawError));
    u.white_seed = mix_seed(seed, id, kWhite);

    std::mt19937_64 rng(mix_seed(seed, id, kCameraDraws));
    std::uniform_real_distribution<double> unit(-1.0, 1.0);
    std::normal_distribution<double> normal(0.0, 1.0);
    u.time_offset_us = std::llround(unit(rng) * e.time_offset_ms * 1000.0);
    const double exposure = std::clamp(1.0 + ph.exposure_spread * normal(rng), 0.5, 1.5);
    const double blue = std::clamp(1.0 + ph.white_balance_spread * normal(rng), 0.5, 1.5);
    const double red = std::clamp(1.0 + ph.white_balance_spread * normal(rng), 0.5, 1.5);
    u.gain_bgr = {exposure * blue, exposure, exposure * red};
  }
}

std::string Scenario::uav_id(int uav) const {
  char id[16];
  std::snprintf(id, sizeof(id), "uav%02d", uav);
  return id;
}

Eigen::Vector2d Scenario::nominal_footprint_m() const {
  const double f = intrinsics_.camera_matrix(0, 0);
  const double alt = options_.formation.altitude_m;
  return {intrinsics_.width / f * alt, intrinsics_.height / f * alt};
}

Eigen::Vector4d Scenario::nominal_coverage_enu() const {
  const Eigen::Vector2d fp = nominal_footprint_m();
  const FormationOptions& f = options_.formation;
  const double half_diag = 0.5 * fp.norm();
  Eigen::Vector4d box(1e300, 1e300, -1e300, -1e300);
  auto include = [&](const Eigen::Vector2d& c) {
    box[0] = std::min(box[0], c.x() - half_diag);
    box[1] = std::min(box[1], c.y() - half_diag);
    box[2] = std::max(box[2], c.x() + half_diag);
    box[3] = std::max(box[3], c.y() + half_diag);
  };
  if (f.path) {
    for (const UavModel& u : uavs_) {
      for (const Eigen::Vector2d& w : u.plan.waypoints) include(w);
    }
  } else {
    for (const UavModel& u : uavs_) include(u.slot);
  }
  return box;
}

int64_t Scenario::nominal_t_us(int64_t frame) const {
  return options_.start_time_us + std::llround(static_cast<double>(frame) / options_.fps * 1e6);
}

double Scenario::seconds_since_start(int64_t t_us) const {
  return static_cast<double>(t_us - options_.start_time_us) * 1e-6;
}

UavFrame Scenario::sample(int uav, int64_t frame) const {
  const UavModel& u = uavs_.at(static_cast<size_t>(uav));
  const FormationOptions& f = options_.formation;
  UavFrame out;
  out.frame = frame;
  out.t_us = nominal_t_us(frame) + u.time_offset_us;
  // Continuous time of this capture, seconds from the nominal start of the recording.
  const double t = seconds_since_start(out.t_us);

  double heading = f.heading_deg;
  double altitude = f.altitude_m;
  Eigen::Vector2d ground = u.slot;
  if (f.path) {
    const double along = f.speed_mps * t;
    heading = u.plan.heading_at(along);
    altitude = u.plan.altitude_m;
    ground = u.plan.point_at(along) + u.lateral(t) * right_of(heading);
  }
  ground += Eigen::Vector2d(u.east(t), u.north(t));
  out.position = Eigen::Vector3d(ground.x(), ground.y(), altitude + u.up(t));
  out.attitude = {u.roll(t), u.pitch(t), wrap_degrees(heading + u.yaw(t))};
  out.pose.position = out.position;
  out.pose.enu_from_cam = enu_from_camera(out.attitude, body_from_camera_);
  out.ground_from_cam = ground_from_cam(intrinsics_.camera_matrix, out.pose);

  // What the UAV reports: GPS position with its drifting error, barometric/rangefinder altitude
  // with its error, the flight controller's attitude estimate with its error.
  TelemetrySample& s = out.telemetry;
  s.frame = frame;
  s.t_us = out.t_us;
  const SensorErrorOptions& e = options_.errors;
  std::array<double, 6> w{};
  if (e.gps_white_m > 0.0 || e.altitude_white_m > 0.0 || e.attitude_white_deg > 0.0 || e.yaw_white_deg > 0.0)
    w = white_draws(u.white_seed, frame);
  const Eigen::Vector3d gps_enu(out.position.x() + u.gps_east(t) + e.gps_white_m * w[0],
                                out.position.y() + u.gps_north(t) + e.gps_white_m * w[1], out.position.z());
  const Geodetic g = enu_.geodetic_from_enu(gps_enu);
  s.lat_deg = g.lat_deg;
  s.lon_deg = g.lon_deg;
  s.alt_agl_m = out.position.z() + u.alt_error(t) + e.altitude_white_m * w[2];
  s.attitude = {out.attitude.roll_deg + u.roll_error(t) + e.attitude_white_deg * w[3],
                out.attitude.pitch_deg + u.pitch_error(t) + e.attitude_white_deg * w[4],
                wrap_degrees(out.attitude.yaw_deg + u.yaw_error(t) + e.yaw_white_deg * w[5])};
  if (options_.rangefinder.kind != RangefinderKind::kNone)
    s.range_m = range_reading(out.position, out.attitude, mix_seed(u.white_seed, static_cast<uint64_t>(frame), 0x4A46));
  return out;
}

double Scenario::range_reading(const Eigen::Vector3d& position, const Attitude& attitude, uint64_t noise_seed) const {
  const RangefinderOptions& r = options_.rangefinder;
  const Eigen::Matrix3d enu_from_body = enu_from_camera(attitude, Eigen::Matrix3d::Identity());
  const Eigen::Vector3d axis = enu_from_body * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d side = enu_from_body * Eigen::Vector3d::UnitX(), side2 = enu_from_body * Eigen::Vector3d::UnitY();
  // The first echo: the nearest surface over the axis and two rings of rays (half and all of the
  // cone's half angle, 8 and 16 rays).
  const double half = 0.5 * r.cone() * kDegToRad;
  double nearest = std::numeric_limits<double>::infinity();
  auto probe = [&](const Eigen::Vector3d& dir) {
    if (const auto hit = terrain_.intersect(position, dir)) nearest = std::min(nearest, (*hit - position).norm());
  };
  probe(axis);
  for (const auto& [fraction, rays] : {std::pair{0.5, 8}, std::pair{1.0, 16}}) {
    const double off = fraction * half;
    for (int k = 0; k < rays; ++k) {
      const double az = 2.0 * std::numbers::pi * k / rays;
      probe((std::cos(off) * axis + std::sin(off) * (std::cos(az) * side + std::sin(az) * side2)).normalized());
    }
  }
  if (!(nearest <= r.max_range())) return std::numeric_limits<double>::quiet_NaN();
  std::mt19937_64 rng(noise_seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  return std::max(0.0, nearest + r.noise() * normal(rng));
}

}  // namespace skystitch
