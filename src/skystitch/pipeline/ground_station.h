// The ground station's per-frame-set pipeline: telemetry priors, candidate pairs, search-region
// matching, batched RANSAC, sub-pixel refinement, ill-formed checks, global alignment, then
// compositing. Estimating an alignment and composing a panorama are separate calls, so that a
// fixed rig (or the last good alignment) can be reused.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/align/global_alignment.h"
#include "skystitch/compose/canvas.h"
#include "skystitch/compose/compositor.h"
#include "skystitch/estimate/ransac.h"
#include "skystitch/estimate/subpixel.h"
#include "skystitch/geo/wgs84.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/match/matcher.h"
#include "skystitch/pipeline/temporal.h"
#include "skystitch/pipeline/uav_node.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

enum class MatcherKind { kSearchRegion, kBruteForce };

struct PairCheckOptions {
  int min_inliers = 30;       // fewer: ill-formed (SkyStitch)
  double max_tilt_deg = 5.0;  // plane tilt after orthorectification above this: ill-formed (paper eq. 8-9)
  bool check() const { return min_inliers >= 4 && max_tilt_deg > 0; }
};

struct GroundStationOptions {
  double min_pair_overlap = 0.1;     // predicted footprint overlap that makes a candidate pair (share of the
                                     //   smaller), measured on footprints grown by prior_sigma_m on every side
  int max_pairs_per_source = 4;      // candidate pairs kept: each source's strongest overlaps (0: all), so the
                                     //   pairs grow linearly with the sources (overlap_graph.h, strongest_pairs)
  MatcherKind matcher = MatcherKind::kSearchRegion;
  MatchOptions match;
  RansacOptions ransac;
  SubpixelOptions subpixel;
  PairCheckOptions checks;
  AlignOptions align;
  double prior_sigma_m = 2.0;        // expected horizontal error of a telemetry prior; weights the priors
  ComposeOptions compose;
  TemporalOptions temporal;          // used when estimate() is given a TemporalState
  bool check() const;
};

struct SourceSetup {
  std::string id;
  CameraCalibration calibration;
};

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
  std::string reason;              // "ok" or why it was dropped
  bool predicted = false;          // dropped, but predicted from its last good homography and the flows (eq. 10)
  double search_radius_px = 0.0;   // radius the search-region matcher used
  bool coarse_pass = false;        // the matcher's coarse vote pass ran (the prior was not yet verified)
  double prior_residual_px = -1.0; // accepted pairs: largest offset of the search prior in the overlap (px of b)
  int64_t comparisons = 0;         // descriptor distances the matcher computed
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
  // The UAV's inter-frame motion as it arrived with the frame (flow_from_frame -1: none sent).
  int64_t flow_from_frame = -1;
  bool flow_valid = false;
  int flow_inliers = 0;
  Eigen::Matrix3d flow_now_from_prev = Eigen::Matrix3d::Identity();
};

struct FrameAlignment {
  int64_t t_us = 0;
  std::vector<SourceResult> sources;
  std::vector<PairResult> pairs;
  std::map<std::string, double> timings_ms;
  int loops_closed = 0;
  double align_rms_px = 0.0;
};

// One frame set: per source, the packet it sent for this capture time, or nothing.
struct FrameSet {
  int64_t t_us = 0;
  int64_t index = 0;                      // running number of the frame set (sub-pixel every k-th)
  std::vector<const FramePacket*> packets;  // per source; nullptr: missing
  // Per source, its last packet before this set (or nullptr): what an extrapolated source shows.
  std::vector<const FramePacket*> held;
};

// The camera pose a telemetry sample reports: WGS84 position to ENU at the ground's height plus the
// altitude above ground, attitude through the mounting. False when the sample is unusable (NaN, or
// not above the ground).
bool telemetry_pose(const LocalEnu& enu, const CameraCalibration& calibration, const TelemetrySample& telemetry,
                    CameraPose* pose);

class GroundStation {
 public:
  // `reference`: origin of the world frame (the scene's). `canvas`: the panorama's placement.
  GroundStation(std::vector<SourceSetup> sources, const Geodetic& reference, const Canvas& canvas,
                GroundStationOptions options, ThreadPool* pool);

  // Without a state every frame set stands alone; with one, the temporal stage (options().temporal)
  // reads and advances it.
  FrameAlignment estimate(const FrameSet& set, TemporalState* state = nullptr) const;
  // Every present source placed by its telemetry prior alone (no matching): the fallback when
  // estimate() cannot run on a frame set.
  FrameAlignment priors_only(const FrameSet& set) const;
  // Composes the frame set with a (possibly reused) alignment; adds "compose" timings to it.
  cv::Mat compose(const FrameSet& set, FrameAlignment* alignment) const;

  const Canvas& canvas() const { return canvas_; }
  const std::vector<SourceSetup>& sources() const { return sources_; }
  const GroundStationOptions& options() const { return options_; }
  // The telemetry prior pano_from_cam of a source, or false when the sample is unusable.
  bool prior(int source, const TelemetrySample& t, Eigen::Matrix3d* pano_from_cam, Eigen::Matrix3d* enu_from_cam) const;

 private:
  std::vector<SourceSetup> sources_;
  void fuse_mekf(const FrameSet& set, const std::vector<PairConstraint>& constraints,
                 const std::vector<char>& have_prediction, const std::vector<Eigen::Matrix3d>& prediction,
                 TemporalState* state, FrameAlignment* out) const;
  void advance_state(const FrameSet& set, const FrameAlignment& out, TemporalState* state) const;

  LocalEnu enu_;
  Canvas canvas_;
  GroundStationOptions options_;
  ThreadPool* pool_;
};

}  // namespace skystitch
