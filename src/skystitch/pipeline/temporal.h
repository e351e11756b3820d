// The temporal stage of the ground station (SkyStitch §3.4): what carries over from one frame set to
// the next.
//  - Failure recovery: a pair that fails (too few inliers, ill-formed) is predicted from its last good
//    homography and the two UAVs' inter-frame flows (paper eq. 10), checked by the same tests, and its
//    sources marked "predicted".
//  - Fusion: stitching is right on average but noisy frame to frame; flow is smooth but drifts. The
//    default fuses them inside the joint least squares: every source's previous alignment advanced by
//    its flow is a temporal prior there (a filter over the whole alignment state). The paper's way is
//    an option: a multiplicative EKF on each camera's rotation quaternion (flow as the process,
//    stitching as the measurement), then the translations re-solved by least squares on the pairs.
//  - GPS drift compensation: after each good frame set, each UAV's offset between its stitched and its
//    telemetry placement corrects its next search prior, and each pair's search radius shrinks from
//    its conservative start to what the last residual supports; a failure resets it.
//  - Late or missing frames: the source's last frame is shown where its flow extrapolates it, for a
//    few frames, or left out, as the options say.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace skystitch {

enum class TemporalMode {
  kStitching,  // every frame set on its own (no temporal stage)
  kFlow,       // the first placement of each source, then its flow only
  kFused,      // stitching fused with flow (default), with failure recovery
};
enum class FusionMethod {
  kJointFilter,  // flow-advanced alignments as temporal priors of the joint least squares (default)
  kMekf,         // the paper's: MEKF on rotation, least-squares translation
};
enum class LatePolicy { kExtrapolate, kDrop };

const char* temporal_mode_name(TemporalMode mode);
const char* fusion_method_name(FusionMethod method);
const char* late_policy_name(LatePolicy policy);

struct TemporalOptions {
  TemporalMode mode = TemporalMode::kFused;
  FusionMethod fusion = FusionMethod::kJointFilter;
  bool recover_pairs = true;          // predict failed pairs from flow (eq. 10); fused mode
  int max_predicted_frames = 40;      // a pair predicted this many frames in a row without a measurement is dropped
  double predicted_pair_weight = 0.3; // weight of a predicted pair against a measured one in the alignment
  bool drift_compensation = true;     // correct search priors by the last stitched offset and shrink radii
  double min_radius_px = 16.0;        // smallest search radius drift compensation goes down to
  double radius_gain = 3.0;           // next radius = gain x last residual + margin
  double radius_margin_px = 8.0;
  LatePolicy late = LatePolicy::kExtrapolate;
  int max_extrapolated_frames = 10;   // a source missing longer than this is left out
  double mekf_process_deg = 0.05;     // MEKF: rotation noise the flow prediction adds per frame (1 sigma)
  double mekf_measurement_deg = 0.2;  // MEKF: rotation noise of one frame set's stitched placement
  double mekf_centre_sigma_m = 0.1;   // MEKF translation step: pull of each centre to its stitched one (the
                                      //   pairs fix only relative positions; a common scale and shift are free)
  bool check() const;
};

// One source's temporal state, at its last real frame.
struct TemporalSource {
  bool valid = false;
  int64_t frame = -1;  // the source's video frame the state is at
  Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();
  int extrapolated = 0;  // frame sets since then shown extrapolated
  bool correction_valid = false;  // drift compensation: pano_from_cam * prior^-1 at `frame`
  Eigen::Matrix3d correction = Eigen::Matrix3d::Identity();
  // MEKF: the filtered enu_from_cam and its error covariance (rad^2, world-frame rotation vector).
  bool filter_valid = false;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
};

// One pair's: its last good homography (measured or predicted) and its search radius.
struct TemporalPair {
  bool valid = false;
  int64_t frame_a = -1, frame_b = -1;
  Eigen::Matrix3d b_from_a = Eigen::Matrix3d::Identity();  // cam_b_from_cam_a at those frames
  int predicted_frames = 0;   // predictions since the last measurement
  double radius_px = 0.0;     // search radius for the next frame set; 0: the starting radius
};

struct TemporalState {
  std::vector<TemporalSource> sources;
  std::map<std::pair<int, int>, TemporalPair> pairs;
};

// Paper eq. 10 in camera pixels: with F = cam_now_from_cam_prev of each UAV,
// H(n+1) = F_b(n+1) H(n) F_a(n+1)^-1. (The paper writes it between orthorectified frames,
// H' = M_b H M_a^-1; the M's cancel, so both forms give the same prediction.)
Eigen::Matrix3d predict_pair(const Eigen::Matrix3d& b_from_a, const Eigen::Matrix3d& flow_a,
                             const Eigen::Matrix3d& flow_b);

// The next search radius after a residual of `residual_px` between the (corrected) search prior and
// the accepted homography: gain x residual + margin, between min_radius_px and start_px.
double next_search_radius(double residual_px, double start_px, const TemporalOptions& options);

// The multiplicative EKF on a rotation (enu_from_cam), error state a rotation vector in the world frame.
struct RotationFilterStep {
  Eigen::Matrix3d rotation;
  Eigen::Matrix3d covariance;
};
// Predict: the flow moved the rotation to `predicted`; its uncertainty grows by process_rad^2.
// Update: a measurement with noise measurement_rad pulls it by the Kalman gain.
RotationFilterStep rotation_filter(const Eigen::Matrix3d& predicted, const Eigen::Matrix3d& covariance,
                                   double process_rad, const Eigen::Matrix3d& measured, double measurement_rad);

// The paper's translation step: with every camera's rotation fixed, the camera centres that best make
// the pairs agree on the ground, plus a weak pull (sigma_m) to the given centres. `pairs` give, per
// accepted pair, matched pixels of a and of b. Ground points are linear in the centre for a known
// rotation, so this is one linear least-squares solve. False when it is singular.
struct CentrePair {
  int a = 0, b = 0;
  std::vector<Eigen::Vector2d> pixels_a, pixels_b;
  double weight = 1.0;
};
bool solve_centres(const std::vector<Eigen::Matrix3d>& camera_matrix, const std::vector<Eigen::Matrix3d>& enu_from_cam,
                   const std::vector<char>& active, const std::vector<CentrePair>& pairs, double pair_sigma_m,
                   double prior_sigma_m, std::vector<Eigen::Vector3d>* centres);

}  // namespace skystitch
