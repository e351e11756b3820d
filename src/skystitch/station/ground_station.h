// The ground-station engine: one frame set in, every source's placement and the panorama out.
// estimate() reads as its steps (SkyStitch sections 3.1-3.4):
//   unpack_features   decode each packet's features (and grey images for the sub-pixel stage)
//   compute_priors    telemetry priors pano_from_cam, flow predictions, search priors (flow-advanced
//                     alignments, else drift-corrected telemetry)
//   select_pairs      candidate pairs from the predicted footprints, each source's strongest
//   match_pairs       search-region (or brute-force) matching around each pair's prior
//   estimate_pairs    batched RANSAC, then the support checks (matches, inliers); pairs the search
//                     region failed on, unverified, matched again over all features
//   refine_pairs      the sub-pixel stage, every k-th frame set
//   check_pairs       the ill-formed-homography check (tilt after orthorectification)
//   check_telemetry   telemetry against the images: sources whose priors contradict their group's
//                     pairs flagged (and placed from the images), pairs contradicting unflagged
//                     priors rejected (align/telemetry_consistency.h)
//   recover_pairs     failed pairs predicted from flow (paper eq. 10)
//   align             global alignment (joint least squares or loop closing, flow as temporal priors)
//   advance_temporal  flow-only and MEKF fusion, drift-compensated priors, extrapolation, the filter
// Estimating an alignment and composing a panorama are separate calls, so that a fixed rig (or the
// last good alignment) can be reused. Stages know nothing about files or the network.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/align/global_alignment.h"
#include "skystitch/align/telemetry_consistency.h"
#include "skystitch/compose/canvas.h"
#include "skystitch/compose/compositor.h"
#include "skystitch/estimate/pair_checks.h"
#include "skystitch/estimate/ransac.h"
#include "skystitch/estimate/subpixel.h"
#include "skystitch/geo/wgs84.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/match/matcher.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/station/frame_alignment.h"
#include "skystitch/station/frame_packet.h"
#include "skystitch/track/temporal_filter.h"
#include "skystitch/util/enum_names.h"
#include "skystitch/util/options.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

class ExposureModel;

enum class MatcherKind { kSearchRegion, kBruteForce };
inline constexpr EnumName<MatcherKind> kMatcherKindNames[] = {{MatcherKind::kSearchRegion, "search"},
                                                              {MatcherKind::kBruteForce, "brute"}};

// What the joint alignment fits of each accepted pair. kSamples: its homography at 25 samples of
// the overlap, the same every frame set (a video's placements stay steady). kMatches: its own
// correspondences (the sub-pixel stage's re-measured points, else RANSAC's inliers), weighed point by
// point: over ground that is not flat (trees, dunes) each pair's homography is only its best plane,
// the planes of neighbouring pairs disagree, and the mosaic that fits the matched points themselves
// has the smaller seams (docs/STITCHING.md, section 8). kAuto: kMatches for a frame set no source's
// flow carries into (photos, a video's first frame set), else kSamples.
enum class AlignPoints { kAuto, kSamples, kMatches };
inline constexpr EnumName<AlignPoints> kAlignPointsNames[] = {
    {AlignPoints::kAuto, "auto"}, {AlignPoints::kSamples, "samples"}, {AlignPoints::kMatches, "matches"}};

struct GroundStationOptions {
  double min_pair_overlap = 0.1;     // predicted footprint overlap that makes a candidate pair (share of the
                                     //   smaller), measured on footprints grown by prior_sigma_m on every side
  int max_pairs_per_source = 4;      // candidate pairs kept: each source's strongest overlaps (0: all), so the
                                     //   pairs grow linearly with the sources (overlap_graph.h, strongest_pairs)
  MatcherKind matcher = MatcherKind::kSearchRegion;
  MatchOptions match;
  int brute_retries = 16;            // search matcher: pairs per frame set matched again over all features when
                                     //   the search region failed and no earlier frame verified their prior
  RansacOptions ransac;
  SubpixelOptions subpixel;
  PairCheckOptions checks;
  AlignOptions align;
  AlignPoints align_points = AlignPoints::kAuto;
  double prior_sigma_m = 2.0;        // expected horizontal error of a telemetry prior; weights the priors
                                     //   (a sample's own h_acc_m, where it states one, replaces it)
  bool check_telemetry = true;       // telemetry and images check each other (check_telemetry step)
  ConsistencyOptions consistency;
  ComposeOptions compose;
  TemporalOptions temporal;          // used when estimate() is given a TemporalFilter
  OptionProblems check() const;
};

struct SourceSetup {
  std::string id;
  CameraCalibration calibration;
};

class GroundStation {
 public:
  // `reference`: origin of the world frame (the scene's). `canvas`: the panorama's placement.
  GroundStation(std::vector<SourceSetup> sources, const Geodetic& reference, const Canvas& canvas,
                GroundStationOptions options, ThreadPool* pool);

  // What estimate() carries from one frame set to the next, for this station's options.
  TemporalFilter make_filter() const;
  // Without a filter, or in TemporalMode::kStitching, every frame set stands alone; with one, the
  // temporal stage reads and advances it. Throws on a broken contract (a frame set of another size).
  FrameAlignment estimate(const FrameSet& set, TemporalFilter* filter = nullptr) const;
  // Every present source placed by its telemetry prior alone (no matching): the fallback when
  // estimate() cannot run on a frame set.
  FrameAlignment priors_only(const FrameSet& set) const;
  // Composes the frame set with a (possibly reused) alignment; adds "compose" timings to it.
  // `exposure`: a kept exposure model, one entry per source of the station; null: estimated per call.
  cv::Mat compose(const FrameSet& set, FrameAlignment* alignment, const ExposureModel* exposure = nullptr) const;

  const Canvas& canvas() const { return canvas_; }
  const LocalEnu& enu() const { return enu_; }
  const std::vector<SourceSetup>& sources() const { return sources_; }
  const GroundStationOptions& options() const { return options_; }
  // The telemetry prior pano_from_cam of a source, or false when the sample is unusable.
  bool prior(int source, const TelemetrySample& t, Eigen::Matrix3d* pano_from_cam, Eigen::Matrix3d* enu_from_cam) const;

  struct Work;  // one frame set's state through the steps (station/estimate_work.h; internal)

 private:
  void unpack_features(Work& w) const;
  void compute_priors(Work& w) const;
  void select_pairs(Work& w) const;
  void match_pairs(Work& w) const;
  void estimate_pairs(Work& w) const;
  void ransac_pairs(Work& w, const std::vector<size_t>& candidates, uint64_t round) const;
  void refine_pairs(Work& w) const;
  void check_pairs(Work& w) const;
  void check_telemetry(Work& w) const;
  void recover_pairs(Work& w) const;
  void align(Work& w) const;
  void advance_temporal(Work& w) const;
  void fuse_mekf(Work& w) const;
  void place_missing(Work& w) const;

  std::vector<SourceSetup> sources_;
  LocalEnu enu_;
  Canvas canvas_;
  GroundStationOptions options_;
  ThreadPool* pool_;
};

}  // namespace skystitch
