// The simulated world: a formation of UAVs over a textured ground (flat, or with relief), their true poses over time,
// and what their sensors report. Rendering is in renderer.h; writing a scene in simulator.h.
//
// Units: metres, seconds, degrees unless a name says otherwise. Every default is the one documented in
// docs/SIMULATOR.md and printed by `skystitch simulate --help`.
#pragma once

#include <array>
#include <memory>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "skystitch/geo/wgs84.h"
#include "skystitch/compose/lens.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/sensor/telemetry.h"
#include "skystitch/sim/noise_process.h"
#include "skystitch/sim/terrain.h"
#include "skystitch/util/enum_names.h"
#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

// Path mode's flight plans: one straight line; a lawnmower survey of `strips` parallel legs joined by
// short transits; two UAVs on straight lines crossing at the reference (the second at path_heading +
// 90 degrees and cross_separation_m higher, as flights crossing are separated in altitude).
enum class PathShape { kLine, kLawnmower, kCross };
inline constexpr EnumName<PathShape> kPathShapeNames[] = {
    {PathShape::kLine, "line"}, {PathShape::kLawnmower, "lawnmower"}, {PathShape::kCross, "cross"}};

struct FormationOptions {
  bool path = false;              // false: a rows x cols hover grid; true: UAVs flying the path_shape
  int rows = 2;                   // grid rows (front to back)
  int cols = 6;                   // grid columns (left to right)
  double overlap = 0.8;           // share of a footprint's width (height) that horizontal (vertical) neighbours share
  double altitude_m = 20.0;       // hover / flight altitude above the ground
  double heading_deg = 0.0;       // grid mode: heading of every UAV and of the grid's front
  double speed_mps = 3.0;         // path mode: ground speed
  double path_heading_deg = 90.0; // path mode: direction of flight, clockwise from north
  PathShape path_shape = PathShape::kLine;
  int strips = 3;                 // lawnmower: parallel legs (sharing the distance flown, speed x seconds)
  double strip_spacing_m = 0.0;   // lawnmower: between legs; 0: 60 % side overlap of the nominal footprint
  double cross_separation_m = 3.0;  // cross: the second UAV flies this much higher
  OptionProblems check() const;
};

// A path mode flight plan: the polyline a UAV follows at constant ground speed (ENU metres), with
// its heading turning smoothly over turn_m before and after each corner.
struct FlightPlan {
  std::vector<Eigen::Vector2d> waypoints;
  double altitude_m = 0.0;
  double turn_m = 2.0;
  double length_m() const;
  // Where the UAV is `s` metres along the plan (clamped to its ends) and its heading there (deg,
  // clockwise from north).
  Eigen::Vector2d point_at(double s) const;
  double heading_at(double s) const;
};

struct CameraSimOptions {
  int width = 1280;               // image width, pixels (even)
  int height = 1024;              // image height, pixels (even)
  double diagonal_fov_deg = 62.3; // field of view across the image diagonal
  int supersample = 2;            // samples per pixel along each axis: the sensor integrates its pixel area
  double k1 = 0.0;                // radial lens distortion (OpenCV model; < 0: barrel), written to the calibration
  double k2 = 0.0;                //   so that the nodes undistort; the truth is the pinhole camera's
  OptionProblems check() const;
};

// True motion of the airframes.
struct MotionOptions {
  double wind_deg = 2.0;          // std of roll and pitch from wind turbulence
  double wind_tau_s = 1.0;        // correlation time of the turbulence
  double yaw_wander_deg = 2.0;    // std of heading wander around the commanded heading (tau 5 s)
  double position_wander_m = 0.3; // std of horizontal position wander while hovering, per axis (tau 4 s)
  double altitude_wander_m = 0.1; // std of true altitude wander (tau 4 s)
  double lateral_drift_m = 0.5;   // path mode: std of cross-track drift (tau 6 s)
  OptionProblems check(double altitude_m) const;
};

// Errors of what the UAV reports against the truth.
struct SensorErrorOptions {
  double gps_error_m = 1.5;       // std of the GPS horizontal error, per axis, slowly drifting
  double gps_tau_s = 30.0;        // correlation time of the GPS error
  double altitude_noise_m = 0.2;  // std of the reported altitude's error (tau 1 s)
  double attitude_noise_deg = 0.3;// std of the reported roll and pitch error (tau 3 s)
  double yaw_noise_deg = 1.0;     // std of the reported yaw (compass) error (tau 10 s)
  double time_offset_ms = 0.0;    // capture times of UAVs are offset by up to +- this, uniformly per UAV
  // White errors: drawn independently for every frame, on top of the correlated ones above (a
  // barometer's or a cheap GPS's jitter). 0: none.
  double gps_white_m = 0.0;       // std per axis
  double altitude_white_m = 0.0;  // std of the reported altitude
  double attitude_white_deg = 0.0;  // std of the reported roll and pitch
  double yaw_white_deg = 0.0;     // std of the reported yaw
  OptionProblems check() const;
};

// Camera-to-camera photometric differences and sensor noise.
struct PhotometricOptions {
  double exposure_spread = 0.10;  // std of each camera's overall exposure gain around 1
  double white_balance_spread = 0.05; // std of each camera's red and blue gains relative to green
  double noise_sigma = 1.0;       // std of additive sensor noise, 8-bit grey levels
  OptionProblems check() const;
};

// Beyond the texture's extent: the fill colour (kNone), or the texture mirrored about its edges
// again and again (kMirror: an unbounded ground for long paths, repeating every two texture
// widths); kAuto mirrors when the formation's nominal coverage leaves the texture.
enum class GroundTiling { kAuto, kNone, kMirror };
inline constexpr EnumName<GroundTiling> kGroundTilingNames[] = {
    {GroundTiling::kAuto, "auto"}, {GroundTiling::kNone, "none"}, {GroundTiling::kMirror, "mirror"}};

// What the texture shows: the image, its mean colour (textureless ground), or one patch of it
// repeated edge to edge (repetitive ground: tiled roofs, crop rows, where features look alike).
enum class Surface { kTexture, kUniform, kRepeat };
inline constexpr EnumName<Surface> kSurfaceNames[] = {
    {Surface::kTexture, "texture"}, {Surface::kUniform, "uniform"}, {Surface::kRepeat, "repeat"}};

// The ground and what moves on it.
struct GroundOptions {
  std::string texture_path;       // image used as the ground texture, centred on the reference, north up
  double texture_gsd_m = 0.017;   // ground size of one texture pixel (the bundled photo: 1.7 cm)
  Surface surface = Surface::kTexture;
  double repeat_m = 2.0;  // kRepeat: the side of the repeated patch (m, on the ground)
  GroundTiling tiling = GroundTiling::kAuto;
  ReliefOptions relief;           // the height field (terrain.h): flat, hills or steps
  int objects = 0;                // moving objects (flat textured patches, 2 m x 1 m)
  double object_speed_mps = 1.5;  // mean speed of the moving objects
  OptionProblems check() const;
};

// A downward distance sensor on the airframe (along the body's down axis): the first echo within
// its cone, with white noise; nothing (NaN) beyond its maximum range. Zero (negative for the noise)
// takes the kind's value: lidar 2 degrees, 0.02 m, 40 m; ultrasonic 30 degrees, 0.03 m, 7 m.
enum class RangefinderKind { kNone, kLidar, kUltrasonic };
inline constexpr EnumName<RangefinderKind> kRangefinderKindNames[] = {
    {RangefinderKind::kNone, "none"}, {RangefinderKind::kLidar, "lidar"}, {RangefinderKind::kUltrasonic, "ultrasonic"}};
struct RangefinderOptions {
  RangefinderKind kind = RangefinderKind::kNone;
  double cone_deg = 0.0;     // full cone angle
  double noise_m = -1.0;     // std of the reading
  double max_range_m = 0.0;  // farthest echo
  double cone() const;
  double noise() const;
  double max_range() const;
  OptionProblems check() const;
};

// Provoked failures: short bursts of frames that no matcher can use, for testing recovery.
enum class FailureKind {
  kBlur,  // strong defocus/motion blur (Gaussian, blur_sigma_px)
  kFlat,  // the camera sees nothing but a uniform grey (lens covered, fog, overexposure)
};
inline constexpr EnumName<FailureKind> kFailureKindNames[] = {{FailureKind::kBlur, "blur"}, {FailureKind::kFlat, "flat"}};
struct FailureOptions {
  int bursts = 0;               // bursts in the whole recording, each on one UAV chosen by the seed
  int burst_frames = 5;         // consecutive frames per burst
  FailureKind kind = FailureKind::kBlur;
  double blur_sigma_px = 8.0;   // kBlur: Gaussian sigma
  OptionProblems check() const;
};
struct FailureBurst {
  int uav = 0;
  int first_frame = 0;
  int frames = 0;
};

struct SimulatorOptions {
  double seconds = 10.0;          // duration
  double fps = 20.0;              // frames per second of every camera
  uint64_t seed = 1;              // every random draw derives from this
  int64_t start_time_us = 1767225600000000LL;  // capture time of frame 0, us since the UNIX epoch (2026-01-01)
  Geodetic reference{1.2966, 103.7764, 0.0};   // ENU origin; the ground plane is at its height
  FormationOptions formation;
  CameraSimOptions camera;
  MotionOptions motion;
  SensorErrorOptions errors;
  PhotometricOptions photometric;
  GroundOptions ground;
  RangefinderOptions rangefinder;
  FailureOptions failures;

  OptionProblems check() const;
  int frame_count() const;
  int uav_count() const;
  // The provoked failure bursts, drawn from the seed (the same options give the same bursts).
  std::vector<FailureBurst> failure_bursts() const;
};

// The lawnmower's distance between legs for a nominal footprint (width across track, height along it; m).
double lawnmower_spacing_m(const FormationOptions& f, const Eigen::Vector2d& footprint);

// The truth and the telemetry of one UAV at one frame.
struct UavFrame {
  int64_t frame = 0;
  int64_t t_us = 0;               // capture time
  CameraPose pose;                // true camera pose (ENU)
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // true airframe position (= camera centre), ENU
  Attitude attitude;              // true attitude
  Eigen::Matrix3d ground_from_cam = Eigen::Matrix3d::Identity();  // exact, from the true pose
  TelemetrySample telemetry;      // what the UAV reports
};

class Scenario {
 public:
  explicit Scenario(const SimulatorOptions& options);

  const SimulatorOptions& options() const { return options_; }
  const CameraIntrinsics& intrinsics() const { return intrinsics_; }
  // The lens's distortion as the renderer applies it (inactive without k1, k2).
  const LensDistortion& lens() const { return *lens_; }
  const Eigen::Matrix3d& body_from_camera() const { return body_from_camera_; }
  const LocalEnu& enu() const { return enu_; }
  const Terrain& terrain() const { return terrain_; }
  int uav_count() const { return static_cast<int>(uavs_.size()); }
  std::string uav_id(int uav) const;

  // Path mode: UAV `uav`'s flight plan (empty waypoints in grid mode).
  const FlightPlan& plan(int uav) const { return uavs_[static_cast<size_t>(uav)].plan; }
  // Where UAV `uav` is meant to be (grid slot or path centre), ENU metres.
  Eigen::Vector2d slot(int uav) const { return uavs_[static_cast<size_t>(uav)].slot; }
  int64_t time_offset_us(int uav) const { return uavs_[static_cast<size_t>(uav)].time_offset_us; }
  // Per-channel (B, G, R) gain of the UAV's camera.
  std::array<double, 3> gain_bgr(int uav) const { return uavs_[static_cast<size_t>(uav)].gain_bgr; }
  // Ground footprint of a level nadir camera at the nominal altitude: width and height, metres.
  Eigen::Vector2d nominal_footprint_m() const;
  // The ground region (e_min, n_min, e_max, n_max) the formation's nominal footprints cover.
  Eigen::Vector4d nominal_coverage_enu() const;

  UavFrame sample(int uav, int64_t frame) const;
  // The rangefinder's first echo from `position` along the airframe's down axis (NaN: no echo).
  double range_reading(const Eigen::Vector3d& position, const Attitude& attitude, uint64_t noise_seed) const;

  // Capture time of a frame on the nominal clock (no per-UAV offset).
  int64_t nominal_t_us(int64_t frame) const;
  // Seconds since the nominal start for a capture time.
  double seconds_since_start(int64_t t_us) const;

 private:
  struct UavModel {
    Eigen::Vector2d slot;
    FlightPlan plan;  // path mode
    int64_t time_offset_us = 0;
    std::array<double, 3> gain_bgr{1, 1, 1};
    SmoothNoise roll, pitch, yaw, east, north, up, lateral;     // true motion
    SmoothNoise gps_east, gps_north, alt_error, roll_error, pitch_error, yaw_error;  // sensor errors
    uint64_t white_seed = 0;  // the per-frame white errors derive from this and the frame index
  };

  SimulatorOptions options_;
  CameraIntrinsics intrinsics_;
  std::shared_ptr<const LensDistortion> lens_;
  Eigen::Matrix3d body_from_camera_;
  LocalEnu enu_;
  Terrain terrain_;
  std::vector<UavModel> uavs_;
};

}  // namespace skystitch
