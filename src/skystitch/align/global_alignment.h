// Global alignment of a frame set: every source's pano_from_cam from the accepted pairwise
// homographies and the telemetry priors. Two methods:
//  - kLoopClosing (SkyStitch): a maximum spanning tree of the overlap graph (by inliers) chains
//    homographies from a root placed by its prior; each remaining edge closes a loop whose error is
//    split evenly along the loop's tree path (rotation, scale/shear from a QR split of the affine
//    part, translation and perspective, each by the same fraction).
//  - kJointLeastSquares: Gauss-Newton over all sources' homographies at once, minimising the
//    panorama-space disagreement of every accepted pair at sample points of its overlap, with the
//    priors as weak constraints; started from the spanning-tree chain.
// A source may also carry a temporal prior: its previous alignment advanced by its inter-frame flow
// (the fused temporal stage). The joint least squares weighs it like a measurement of the whole
// footprint (temporal_sigma_px), which makes the solution a filter over the alignment state: the
// pairs keep sources consistent with each other, the flow keeps each one steady from frame to frame,
// and the GPS terms pull the formation back slowly. Loop closing uses it only for the gauge.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "skystitch/util/enum_names.h"
#include "skystitch/util/options.h"

namespace skystitch {

enum class AlignMethod { kJointLeastSquares, kLoopClosing };
inline constexpr EnumName<AlignMethod> kAlignMethodNames[] = {{AlignMethod::kJointLeastSquares, "joint-ls"},
                                                              {AlignMethod::kLoopClosing, "loop-closing"}};
inline const char* align_method_name(AlignMethod method) { return enum_name(kAlignMethodNames, method); }

struct AlignOptions {
  AlignMethod method = AlignMethod::kJointLeastSquares;
  double prior_sigma_px = 100.0;  // how far (pano px) a prior may misplace a frame (GPS); sets its weak weight
  double prior_shape_sigma = 0.03; // how much a prior may misshape a footprint (attitude, altitude), as a
                                   //   share of the footprint's radius
  double pair_sigma_px = 0.3;     // how far an accepted pair's homography may be off in its overlap
  int gauss_newton_steps = 10;    // joint least squares only (Levenberg-Marquardt steps)
  double temporal_sigma_px = 0.1; // how far (pano px) a temporal prior may misplace a footprint point
  // Joint least squares: the scale stays tied to the altitude. Where the placed sources' mean size
  // is off their priors' by more than this share (linear; 0.01: 0.4 m of altitude at 40 m, what a
  // barometric relative altitude holds), one residual pulls the mean back within it, harder round
  // by round (pairs that disagree with each other in scale, trees under a low camera, would
  // otherwise shrink a survey). Sources with a temporal prior are left to the filter. 0: off.
  double max_scale_error = 0.01;
  OptionProblems check() const {
    return OptionProblems()
        .at_least("max_scale_error", max_scale_error, 0.0)
        .above("prior_sigma_px", prior_sigma_px, 0.0)
        .above("prior_shape_sigma", prior_shape_sigma, 0.0)
        .above("pair_sigma_px", pair_sigma_px, 0.0)
        .at_least("gauss_newton_steps", gauss_newton_steps, 1)
        .above("temporal_sigma_px", temporal_sigma_px, 0.0);
  }
};

struct SourcePrior {
  bool valid = false;  // false: no usable telemetry for this frame
  Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();
  int width = 0;
  int height = 0;
  double sigma_px = 0.0;        // 1 sigma of the prior's position (pano px); 0: AlignOptions::prior_sigma_px
  bool start_only = false;      // !valid, but pano_from_cam is a placement to start the joint solve from
                                //   (a flagged source where its pairs put it: telemetry_consistency.h)
  bool centre_valid = false;    // !valid, but its image centre belongs at `centre` (a flagged source whose
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // yaw is wrong and GPS right), held by sigma_px
  bool temporal_valid = false;  // the previous alignment advanced by the flow (fused temporal stage)
  Eigen::Matrix3d temporal_pano_from_cam = Eigen::Matrix3d::Identity();
};

struct PairConstraint {
  int a = 0;
  int b = 0;
  Eigen::Matrix3d b_from_a = Eigen::Matrix3d::Identity();  // cam_b_from_cam_a
  std::vector<Eigen::Vector2d> points_a;                   // sample points of the overlap, pixels of a
  double weight = 1.0;                                     // relative confidence
  bool predicted = false;  // predicted from the last good pair and the flows (eq. 10), not measured
  double sigma_px = 0.0;   // its measured residual, panorama px; above AlignOptions::pair_sigma_px it
                           //   replaces it (joint least squares)
  // Where each of points_a was measured in b (pixels of b) when points_a are the pair's own
  // correspondences (GroundStationOptions::align_points); empty: points_a are overlap samples
  // whose partners are b_from_a(points_a).
  std::vector<Eigen::Vector2d> points_b{};
};

// Point k of a pair in b: its measured partner, or where the pair's homography puts points_a[k].
Eigen::Vector2d pair_partner(const PairConstraint& c, size_t k);

// kStitched: placed through at least one measured pair. kPredicted: placed by pairs predicted from
// flow or by its own flow-advanced alignment only. kExtrapolated: no frame for this instant; its
// last frame is shown where its flow extrapolates it. kPrior: telemetry only. kMissing: not shown.
enum class SourceState { kStitched, kPredicted, kExtrapolated, kPrior, kMissing };
inline constexpr EnumName<SourceState> kSourceStateNames[] = {{SourceState::kStitched, "stitched"},
                                                              {SourceState::kPredicted, "predicted"},
                                                              {SourceState::kExtrapolated, "extrapolated"},
                                                              {SourceState::kPrior, "prior"},
                                                              {SourceState::kMissing, "missing"}};
inline const char* source_state_name(SourceState state) { return enum_name(kSourceStateNames, state); }

struct AlignReport {
  std::vector<Eigen::Matrix3d> pano_from_cam;
  std::vector<SourceState> state;
  double pair_rms_px = 0.0;  // panorama-space disagreement of the pairs at their sample points
  int steps = 0;             // Gauss-Newton steps taken (joint least squares)
  int loops_closed = 0;      // loop-closing corrections applied (loop closing)
  int scale_held = 0;        // sources whose shape was held to keep the mean scale (joint least squares)
};

// A placement's footprint size against its prior's: the square root of their areas' ratio (1: the
// size the telemetry gives).
double scale_against_prior(const Eigen::Matrix3d& pano_from_cam, const SourcePrior& prior);

AlignReport align_sources(const std::vector<SourcePrior>& priors, const std::vector<PairConstraint>& pairs,
                          const AlignOptions& options);

// The RMS panorama-space disagreement of `pairs` under `pano_from_cam` (sources marked missing skipped).
double pair_disagreement_px(const std::vector<Eigen::Matrix3d>& pano_from_cam, const std::vector<SourceState>& state,
                            const std::vector<PairConstraint>& pairs);

// E^f for a pano-to-pano correction E near the identity, f in [0, 1]: E^0 = I, E^1 = E.
Eigen::Matrix3d fractional_correction(const Eigen::Matrix3d& correction, double fraction);

}  // namespace skystitch
