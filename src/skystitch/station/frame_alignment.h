// What the ground station estimates for one frame set: per pair, what matching, RANSAC, the
// sub-pixel stage and the checks found; per source, where it is placed and why; and a report per
// step of GroundStation::estimate(). frames.jsonl (station/frame_record.h) writes it.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "skystitch/align/global_alignment.h"
#include "skystitch/align/telemetry_consistency.h"
#include "skystitch/estimate/pair_checks.h"
#include "skystitch/track/frame_flow.h"

namespace skystitch {

struct PairResult {
  int a = 0, b = 0;                // source indices, a < b
  double predicted_overlap = 0.0;  // from the priors
  int matches = 0;
  int inliers = 0;                 // RANSAC inliers
  double rms_px = 0.0;             // residual RMS: of the sub-pixel points when refined, else of the inliers
  double tilt_deg = 0.0;
  bool refined = false;            // the sub-pixel stage ran and succeeded
  int refined_points = 0;
  std::string refine_note;         // why the sub-pixel stage did not refine (empty when it did or did not run)
  bool accepted = false;
  PairRejection rejection = PairRejection::kNone;  // why it was dropped (kNone: accepted, or not yet checked)
  bool predicted = false;          // dropped, but predicted from its last good homography and the flows (eq. 10)
  double search_radius_px = 0.0;   // radius the search-region matcher used
  bool coarse_pass = false;        // the matcher's coarse vote pass ran (the prior was not yet verified)
  bool brute_retry = false;        // matched again over all features after the search region failed, and kept
  double prior_residual_px = -1.0; // accepted pairs: largest offset of the search prior in the overlap (px of b)
  int64_t comparisons = 0;         // descriptor distances the matcher computed
  double seam_residual_px = -1.0;  // accepted: its homography against the final mosaic over its overlap, RMS,
                                   //   px of b (-1: not placed)
  double match_residual_px = -1.0; // accepted: its correspondences against the final mosaic (a's point
                                   //   carried into b by the placements, against where it was measured),
                                   //   median, px of b (-1: not placed)
  double telemetry_sigmas = 0.0;   // kContradictsTelemetry: how far its placement is from the priors' (sigmas)
  Eigen::Matrix3d b_from_a = Eigen::Matrix3d::Identity();  // cam_b_from_cam_a as estimated
  Eigen::Matrix3d b_from_a_prior = Eigen::Matrix3d::Identity();
};

struct SourceResult {
  SourceState state = SourceState::kMissing;
  int64_t frame = -1;
  bool prior_valid = false;
  bool telemetry_held = false;
  int features = 0;
  Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();
  Eigen::Matrix3d prior_pano_from_cam = Eigen::Matrix3d::Identity();
  // kExtrapolated: where the camera is now by its last flow (`frame` is the last frame it sent and
  // pano_from_cam that frame's alignment).
  Eigen::Matrix3d extrapolated_pano_from_cam = Eigen::Matrix3d::Identity();
  InterFrameMotion flow;  // as it arrived with the frame (from_frame -1: none sent)
  bool features_at_ground = false;  // the sender sent none (a third-party stream): computed on arrival
  double prior_sigma_px = 0.0;  // 1 sigma of the prior's position (its h_acc_m, else the station's prior_sigma_m)
  // Its prior against its group's pairs (check_telemetry); flagged: placed from the images only.
  Disagreement telemetry;
};

// What each step of GroundStation::estimate() did, for logs and tests (not written to frames.jsonl).
struct EstimateSteps {
  int sources = 0;              // present in the frame set
  int unreadable_features = 0;  // feature blobs that did not decode (the source is matched with none)
  int priors = 0;               // sources with a usable telemetry prior
  int predictions = 0;          // sources whose last alignment the flow advanced
  int corrected_priors = 0;     // search priors corrected by drift compensation
  int flow_priors = 0;          // search priors from the last alignment advanced by the flow
  int candidate_pairs = 0;
  int64_t comparisons = 0;      // descriptor distances, all pairs
  int coarse_passes = 0;
  int brute_retries = 0;        // pairs matched again over all features (estimate_pairs)
  int ransac_problems = 0;      // pairs with 4 or more matches
  int refined = 0;              // pairs the sub-pixel stage re-solved
  int accepted = 0;
  int recovered = 0;            // failed pairs predicted from flow (eq. 10)
  int telemetry_flagged = 0;    // sources whose telemetry contradicts their pairs (placed from the images)
  int contradicting_pairs = 0;  // pairs rejected as contradicting unflagged telemetry
  int flow_placed = 0;          // temporal stage: sources placed by flow only (flow mode)
  int extrapolated = 0;
  int drift_placed = 0;         // prior-only sources placed by their drift-compensated prior
};

struct FrameAlignment {
  int64_t t_us = 0;
  std::vector<SourceResult> sources;
  std::vector<PairResult> pairs;
  std::map<std::string, double> timings_ms;
  int loops_closed = 0;
  int scale_held = 0;    // sources whose footprint size the alignment held to their altitude (max_scale_error)
  double align_rms_px = 0.0;
  // The accepted pairs' correspondences against the final mosaic, all pairs together: median, px of
  // each pair's b (the seams' misalignment at the matched features); -1: none placed.
  double match_residual_px = -1.0;
  int match_points = 0;
  EstimateSteps steps;
};

}  // namespace skystitch
