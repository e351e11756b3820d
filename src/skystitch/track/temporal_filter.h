// The temporal stage of the ground station (SkyStitch section 3.4): what carries over from one frame
// set to the next, held by one TemporalFilter per run.
//  - Prediction: each source's last alignment advanced by the inter-frame flow its UAV sent with the
//    new frame, when the flow starts at the frame the filter holds.
//  - Fusion: stitching is right on average but noisy frame to frame; flow is smooth but drifts. The
//    default fuses them inside the joint least squares: the predictions are temporal priors there
//    (a filter over the whole alignment state). The paper's way is an option: a multiplicative EKF
//    on each camera's rotation (flow as the process, stitching as the measurement), then the
//    translations re-solved by least squares on the pairs (fuse_mekf).
//  - GPS drift compensation: after each good frame set, each UAV's offset between its stitched and
//    its telemetry placement corrects its next search prior, and each pair's search radius shrinks
//    from its conservative start to what the last residual supports; a failure resets it.
//  - Failure recovery: a pair that fails is predicted from its last good homography and both flows
//    (paper eq. 10), for at most max_predicted_frames in a row.
//  - Late or missing frames: the source's last frame is shown where its flow extrapolates it, for a
//    few frame sets, or left out, as the options say.
// The ground station asks the filter at each of its steps and tells it the outcome at the end
// (advance()); the filter knows nothing of frames, features or the network.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "skystitch/track/frame_flow.h"
#include "skystitch/util/enum_names.h"
#include "skystitch/util/options.h"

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

inline constexpr EnumName<TemporalMode> kTemporalModeNames[] = {
    {TemporalMode::kStitching, "stitch"}, {TemporalMode::kFlow, "flow"}, {TemporalMode::kFused, "fused"}};
inline constexpr EnumName<FusionMethod> kFusionMethodNames[] = {{FusionMethod::kJointFilter, "joint"},
                                                                {FusionMethod::kMekf, "mekf"}};
inline constexpr EnumName<LatePolicy> kLatePolicyNames[] = {{LatePolicy::kExtrapolate, "extrapolate"},
                                                            {LatePolicy::kDrop, "drop"}};
inline const char* temporal_mode_name(TemporalMode m) { return enum_name(kTemporalModeNames, m); }
inline const char* fusion_method_name(FusionMethod m) { return enum_name(kFusionMethodNames, m); }
inline const char* late_policy_name(LatePolicy p) { return enum_name(kLatePolicyNames, p); }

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
  OptionProblems check() const;
  bool fused() const { return mode == TemporalMode::kFused; }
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

// The panorama's frame for the MEKF, which works on camera poses over the ground: pano_from_ground
// and ground_from_pano (the canvas's), and its metres per pixel.
struct PanoGround {
  Eigen::Matrix3d pano_from_ground = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d ground_from_pano = Eigen::Matrix3d::Identity();
  double gsd_m = 0.05;
};

// One source in fuse_mekf(): its camera matrix, whether it was placed by stitching this frame set,
// and its placement (replaced by the fused one).
struct MekfSource {
  Eigen::Matrix3d camera_matrix = Eigen::Matrix3d::Identity();
  bool stitched = false;
  Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();
};

// What the ground station tells the filter at the end of a frame set.
struct SourceOutcome {
  bool present = false;  // a frame of this source was in the set
  int64_t frame = -1;
  bool placed = false;   // stitched or predicted: its alignment is good to carry over
  Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();
  bool prior_valid = false;
  Eigen::Matrix3d prior_pano_from_cam = Eigen::Matrix3d::Identity();
};
struct PairOutcome {
  int a = 0, b = 0;
  bool accepted = false;   // measured and accepted
  bool predicted = false;  // recovered from flow (eq. 10)
  int64_t frame_a = -1, frame_b = -1;
  Eigen::Matrix3d b_from_a = Eigen::Matrix3d::Identity();
  double prior_residual_px = -1.0;  // accepted: largest offset of the search prior in the overlap
};

// Where a source that sent no frame is shown: its last frame at the alignment the filter holds, and
// where its flow extrapolates the camera now.
struct Extrapolation {
  int64_t frame = -1;  // the last frame it sent
  Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d advanced_pano_from_cam = Eigen::Matrix3d::Identity();
};

class TemporalFilter {
 public:
  // `start_radius_px`: the matcher's search radius before drift compensation shrinks it.
  TemporalFilter(TemporalOptions options, double start_radius_px);
  const TemporalOptions& options() const { return options_; }
  // Forgets everything (nothing of a failed frame set may carry over).
  void reset();

  // The source's last alignment advanced by the flow that came with its new frame; none when the
  // filter holds no alignment of the frame the flow starts at.
  std::optional<Eigen::Matrix3d> predict(int source, const InterFrameMotion& flow) const;
  // The search radius of a pair whose corrected prior was verified by the last frame set (below the
  // start radius: no coarse vote is needed); none otherwise.
  std::optional<double> verified_radius(int a, int b) const;
  // A pair that failed this frame set, predicted from its last good homography and both flows (eq.
  // 10) when they chain up to now and each flow has `min_flow_inliers`; none otherwise.
  std::optional<Eigen::Matrix3d> recover_pair(int a, int b, const InterFrameMotion& flow_a,
                                              const InterFrameMotion& flow_b, int min_flow_inliers) const;
  // The paper's fusion: each stitched source's rotation filtered (flow-predicted, stitching-measured),
  // then the centres re-solved on the pairs; the filtered pose corrects each stitched placement.
  // `predictions` per source (from predict()). False when the centre solve is singular (nothing
  // changed then but the rotation filters).
  bool fuse_mekf(const PanoGround& pano, const std::vector<std::optional<Eigen::Matrix3d>>& predictions,
                 const std::vector<CentrePair>& pairs, double pair_sigma_m, std::vector<MekfSource>* sources);
  // A telemetry prior corrected by the source's last stitched offset (drift compensation, which the
  // last stitched frame verified: a few pixels off instead of the raw GPS error); none when drift
  // compensation is off or no stitched offset is known.
  std::optional<Eigen::Matrix3d> corrected_prior(int source, const Eigen::Matrix3d& prior) const;
  // A source with no frame in this set: where its last frame `last_frame` (sent with `last_flow`)
  // is shown, while the late policy and max_extrapolated_frames allow; none otherwise.
  std::optional<Extrapolation> extrapolate(int source, int64_t last_frame, const InterFrameMotion& last_flow) const;
  // The frame set's outcome: what the next one starts from.
  void advance(const std::vector<SourceOutcome>& sources, const std::vector<PairOutcome>& pairs);

 private:
  // One source's state, at its last real frame.
  struct Source {
    bool valid = false;
    int64_t frame = -1;  // the source's video frame the state is at
    Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();
    int extrapolated = 0;           // frame sets since then shown extrapolated
    bool correction_valid = false;  // drift compensation: pano_from_cam * prior^-1 at `frame`
    Eigen::Matrix3d correction = Eigen::Matrix3d::Identity();
    // MEKF: the filtered enu_from_cam and its error covariance (rad^2, world-frame rotation vector).
    bool filter_valid = false;
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  };
  // One pair's: its last good homography (measured or predicted) and its search radius.
  struct Pair {
    bool valid = false;
    int64_t frame_a = -1, frame_b = -1;
    Eigen::Matrix3d b_from_a = Eigen::Matrix3d::Identity();  // cam_b_from_cam_a at those frames
    int predicted_frames = 0;  // predictions since the last measurement
    double radius_px = 0.0;    // search radius for the next frame set; 0: the starting radius
  };
  const Source* source(int s) const;
  void grow(size_t sources);
  bool filter_rotation(const PanoGround& pano, const std::optional<Eigen::Matrix3d>& prediction, int s,
                       const MekfSource& in, Eigen::Matrix3d* measured_rotation, Eigen::Vector3d* centre);

  TemporalOptions options_;
  double start_radius_px_;
  std::vector<Source> sources_;
  std::map<std::pair<int, int>, Pair> pairs_;
};

}  // namespace skystitch
