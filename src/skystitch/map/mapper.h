// The accumulating map's registration (issue 15): frames of one or more UAVs flying paths, each
// kept as a keyframe once it has moved far enough from its source's last one, registered to that
// predecessor (features, search region predicted by the on-board flow) and to every earlier
// keyframe of any source that its footprint overlaps (the map already built: loops closed, paths of
// other UAVs merged), then placed by a pose-graph least squares (pose_graph.h) over a window of the
// newest keyframes; a tie that reaches outside the window closes a loop: the solve moves its earlier
// end too, and re-solves the loop's region (a window either side of that end) where the window
// leaves its seam open. finish() solves everything once more; compose() blends the keyframes into
// a TileMap.
//
// Positioning:
//  - kGps: GPS, altitude and attitude priors (the map is georeferenced through them).
//  - kDenied: no GPS after the first keyframe (its fix, or the origin, fixes where the map starts);
//    altitude and attitude priors, as indoors with a rangefinder and an IMU.
//  - kImages: no telemetry at all: the first keyframe is placed looking straight down from
//    assumed_altitude_m, north up, at the origin; the map is right up to scale and rotation.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/estimate/ransac.h"
#include "skystitch/feature/feature_set.h"
#include "skystitch/feature/terrain_class.h"
#include "skystitch/geo/wgs84.h"
#include "skystitch/map/height_map.h"
#include "skystitch/map/keyframe_store.h"
#include "skystitch/map/pose_graph.h"
#include "skystitch/map/tile_map.h"
#include "skystitch/match/matcher.h"
#include "skystitch/sensor/telemetry.h"
#include "skystitch/util/enum_names.h"
#include "skystitch/util/status.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

enum class Positioning { kGps, kDenied, kImages };
inline constexpr EnumName<Positioning> kPositioningNames[] = {
    {Positioning::kGps, "gps"}, {Positioning::kDenied, "gps-denied"}, {Positioning::kImages, "images"}};

struct MapperOptions {
  Positioning positioning = Positioning::kGps;
  double keyframe_overlap =
      0.7;                    // a frame becomes a keyframe when it shares less than this with the last one
  // Newest keyframes the incremental solve moves. Strips laid beside earlier ones strain against
  // them where the solve holds too short a stretch of the new strip: over bench/map_cost.sh's
  // survey in 20 strips, 8 left the final map 0.26 m (p95, 9 GSD) from the truth after a similarity
  // and its loop seams 3.6 px (p95) as built; 16 left 0.04 m and 2.8 px.
  int window = 16;
  // The incremental solves' iterations at most (the window's and a loop region's; the final solve
  // takes up to 100). They place keyframes for the next ones' matching, in about 3 iterations; a
  // few converge slowly, and the final solve settles what they leave.
  int incremental_iterations = 10;
  // And they stop once an iteration gains less than this share of the cost. Traced over long
  // lawnmower surveys, a window's cost falls three- to fourfold in its first two iterations and by
  // the third or fourth is within 0.5 % of where 40 iterations leave it; the rest is a slow tail
  // (1e-5 to 1e-4 of the cost an iteration) that moves no keyframe the next one's matching would
  // notice. The final solve goes on to Ceres's 1e-6.
  double incremental_tolerance = 1e-3;
  // Every keyframe is solved together, over a share of the ties' points, once the map has
  // relax_first keyframes and again each time it has grown by relax_growth since (0: only at the end).
  // Held fixed once they leave the window, earlier strips keep what their windows left unsettled,
  // and each strip was fitted to the last one's: over bench/map_cost.sh's survey in 20 strips the
  // window solves strained from the 9th strip on (iterations per keyframe 2.8 rising to 8, loop seams
  // as built 2.8 px p95); relaxed at 64, 96, 144 ... 1094 keyframes they stayed at 2.7 to the end
  // (seams 0.05 px p95). Growing geometrically, the relaxations cost about three times one of the size
  // the map ends at, shared over all its frames: flat per frame as the map grows.
  double relax_growth = 1.5;
  int relax_first = 64;
  // The relaxation's share of the ties' points, in views per keyframe (the final solve takes all
  // that --max-memory lets it); the points it leaves out are put where their rays then meet.
  int relax_views_per_keyframe = 150;
  int map_neighbours = 4;     // earlier keyframes (beyond the predecessor) a keyframe is matched with
  bool move_loop_ends = true;  // the window's solve also moves the earlier keyframes its loops reach
  double loop_seam_px = 1.0;  // a loop whose seam the window solve leaves above this re-solves everything
  double min_neighbour_overlap = 0.15;  // footprint overlap share (of the smaller) for a map neighbour
  int max_points_per_tie = 100;         // matches kept per pair (spread over the overlap)
  // Points of the older keyframe's other ties found again in the newer one, kept per pair (spread;
  // 0: all of them). They tie consecutive pairs' scales together; beyond a hundred they only repeat
  // the ground that b's other ties already see.
  int max_carried_per_tie = 100;
  int min_inliers = 25;                 // fewer RANSAC inliers: the pair is not used
  double max_parallax_px = 80.0;        // relief: matches this far off the pair's homography may still tie
  // After a solve, a tie point whose reprojection stays beyond the larger of this (px per detection
  // shrink) and 4 x its tie's median is left out of later solves (a false match, a stray track).
  double reject_px = 4.0;
  bool refine_ties = true;              // re-measure tie points by Lucas-Kanade (sub-pixel heights)
  bool ranger_on_map_altitude =
      true;  // a range reading hangs from the map's camera height, not the telemetry's
  double gps_sigma_m = 3.0;             // how far the GPS may put a camera (m)
  double altitude_sigma_m = 0.5;        // how far the altitude may be off (m)
  double tilt_sigma_deg = 1.5;          // roll and pitch of the camera (deg)
  double yaw_sigma_deg = 5.0;           // heading of the camera (deg)
  double assumed_altitude_m = 50.0;     // kImages: the first camera's height, which sets the map's scale
  double jpeg_quality = 95;             // keyframes are kept JPEG-compressed until compose()
  KeyframeStoreOptions keyframe_store;  // their pictures and features: in memory up to a bound, then spilled
  MatchOptions match;
  RansacOptions ransac;
  PoseGraphOptions graph = [] {
    PoseGraphOptions g;
    g.max_memory_bytes = 512ll << 20;  // as the tiles' (TileMapOptions)
    return g;
  }();
  OptionProblems check() const;
};

// How a keyframe was placed.
enum class KeyframeState {
  kRegistered,  // tied to its predecessor or to the map
  kTelemetry,   // no tie: where its telemetry puts it
  kUnplaced,    // no tie and no telemetry: not in the map
};
inline constexpr EnumName<KeyframeState> kKeyframeStateNames[] = {{KeyframeState::kRegistered, "registered"},
                                                                  {KeyframeState::kTelemetry, "telemetry"},
                                                                  {KeyframeState::kUnplaced, "unplaced"}};

struct MapKeyframe {
  int source = 0;
  int64_t frame = -1;
  int64_t t_us = 0;
  int width = 0, height = 0;
  Eigen::Matrix3d camera_matrix = Eigen::Matrix3d::Identity();  // undistorted pixels
  bool has_telemetry = false;
  TelemetrySample telemetry;
  MapPose pose;
  PosePrior prior;
  // The height of the plane the map draws this keyframe on (ENU m): the median of the ground points
  // its ties see, the local ground under a map whose heights the pose graph measures.
  double ground_height_m = 0.0;
  KeyframeState state = KeyframeState::kUnplaced;
  int predecessor_inliers = 0;    // RANSAC inliers of the tie to the source's previous keyframe (0: none)
  int map_ties = 0;               // ties to earlier keyframes other than the predecessor
  bool attitude_flagged = false;  // its images and GPS agreed against its reported heading
  double attitude_disagreement_deg = 0.0;
  TerrainMeasure terrain;  // what its frame showed (MapFrameInput::terrain)
  // Of its features (the picture and the features themselves: Mapper::keyframe_data): how many, and
  // full-image pixels per pixel of the image they were detected on.
  int feature_count = 0;
  float detect_scale = 1.0f;
};

// Where the rays of x_a in a and x_b in b pass closest (their midpoint), under the keyframes' poses;
// nullopt where they meet behind a camera or cross at an angle whose sine squared is min_sin2 or less.
std::optional<Eigen::Vector3d> rays_meet(const MapKeyframe& a, const Eigen::Vector2d& x_a,
                                         const MapKeyframe& b, const Eigen::Vector2d& x_b, double min_sin2);

struct MapperStats {
  int64_t frames = 0;  // frames offered
  int64_t keyframes = 0;
  int64_t ties = 0;  // accepted pairs
  int64_t rejected_pairs = 0;
  int64_t contradicting_pairs = 0;  // of those, pairs that turned a camera far from its telemetry
  int64_t attitude_flagged = 0;     // keyframes whose reported heading the images overruled
  int64_t loops = 0;                // keyframes tied beyond the window (loops closed)
  int64_t whole_solves = 0;         // loop regions re-solved (at most one per window of keyframes)
  int64_t relaxations = 0;          // every keyframe solved together while mapping (relax_growth)
  double relax_s = 0.0;             // their time, also counted in solve_s
  // The largest disagreement between where a source's telemetry moved its view since its last
  // keyframe and where its images (the flow) moved it, and at which frame (m; -1: none measured).
  double telemetry_slide_m = 0.0;
  int telemetry_slide_source = -1;
  int64_t telemetry_slide_frame = -1;
  int64_t telemetry_fallbacks = 0;
  int64_t dropped = 0;  // frames refused (no image, bad features, no camera)
  int64_t range_readings = 0;  // frames with a rangefinder reading (and an attitude to point it)
  int64_t rejected_points = 0;  // tie points left out of the solves (MapperOptions::reject_px)
  double solve_s = 0.0, match_s = 0.0;
  // The solves' work, a measure of their cost that no other load on the machine changes: each
  // solve's views (reprojection residuals) times its iterations, summed.
  int64_t solve_view_iterations = 0;
  int64_t solve_iterations = 0;
  double last_rms_px = 0.0;  // of the last solve
};

// One frame as the mapper takes it: the undistorted image, its features (any detection scale)
// and, when the node sent it, the flow from the source's previous frame.
struct MapFrameInput {
  int source = 0;
  int64_t frame = -1;
  int64_t t_us = 0;
  const cv::Mat* image = nullptr;  // BGR, undistorted
  const FeatureSet* features = nullptr;
  Eigen::Matrix3d camera_matrix = Eigen::Matrix3d::Identity();
  bool has_telemetry = false;  // a usable sample (sensor/calibration.h's telemetry_pose accepts it)
  TelemetrySample telemetry;
  Eigen::Matrix3d body_from_camera = Eigen::Matrix3d::Identity();
  bool flow_valid = false;  // now_from_prev holds cam_now_from_cam_prev (prev: frame - 1 of this source)
  Eigen::Matrix3d now_from_prev = Eigen::Matrix3d::Identity();
  TerrainMeasure terrain;  // the frame's ground kind (feature/terrain_class.h), kept with its keyframe
};

class Mapper {
 public:
  Mapper(MapperOptions options, const LocalEnu& enu);
  ~Mapper();
  Mapper(const Mapper&) = delete;
  Mapper& operator=(const Mapper&) = delete;

  // Takes one frame; true when it became a keyframe. An error (and the frame dropped, counted) for
  // a frame without an image or with features that do not fit it.
  Result<bool> add(const MapFrameInput& frame);
  // The final solve over every keyframe.
  PoseGraphReport finish();
  // Blends every placed keyframe, oldest first, into `map` (map pixels u = (E - e0) / gsd,
  // v = (n0 - N) / gsd); frames that fail to blend are counted in *failed.
  // blend_ms (optional): per blended keyframe, its time (decode and blend).
  // heights (optional): each map pixel drawn from its ground point at the fused height (a keyframe's
  // own plane where the raster has none), so that relief does not displace it: an orthomosaic.
  Status compose(TileMap* map, const Eigen::Vector2d& origin_en, double gsd_m, int* failed = nullptr,
                 std::vector<double>* blend_ms = nullptr, const HeightMap* heights = nullptr) const;

  const std::vector<MapKeyframe>& keyframes() const { return keyframes_; }
  // Keyframe k's picture and features (read back from the spill directory where the store's bound
  // spilled them); null, logged and counted (store_errors()) where they cannot be read.
  // keep false: for a pass over every keyframe (KeyframeStore::get).
  std::shared_ptr<const KeyframeData> keyframe_data(size_t k, bool keep = true) const;
  KeyframeStoreStats store_stats() const { return store_.stats(); }
  // Spills the keyframes' pictures and features down to `bytes` in memory (KeyframeStore::trim):
  // once matching and the heights are done, their memory is the rasters'.
  Status trim_keyframe_memory(int64_t bytes) const { return store_.trim(bytes); }
  // New memory bounds, as what is beside them changes (MapSession): the keyframes' pictures and
  // features (spilled down to it now) and the final solve's (PoseGraphOptions::max_memory_bytes).
  Status set_keyframe_memory(int64_t bytes) { return store_.set_max_memory(bytes); }
  void set_solve_memory(int64_t bytes) { options_.graph.max_memory_bytes = bytes; }
  // Memory the ties hold (their matches, points and flags; B).
  int64_t tie_bytes() const;
  const std::vector<TiePoints>& ties() const { return ties_; }
  const MapperStats& stats() const { return stats_; }
  // Keyframes whose picture or features could not be kept or read back (KeyframeStore's errors: a
  // spill that failed keeps them in memory; a damaged spill file drops that pair or picture).
  int64_t store_errors() const { return store_errors_.load(); }
  const MapperOptions& options() const { return options_; }
  // The newest keyframe of `source` (-1: none yet).
  long last_keyframe_of(int source) const;
  // Where the map's seams meet: tie t's points where the map draws them from i and where it draws
  // them from j, apart (median, in map pixels of j's ground size), each drawn at its own
  // triangulated height (an orthomosaic over the measured surface). on_planes: each keyframe on its
  // plane instead, which over relief is the overlap's parallax.
  double tie_residual_px(size_t t, bool on_planes = false) const;
  // Kinds of ties: along a source's path within the window, a loop (the same source, beyond the
  // window), or between two sources.
  enum class TieKind { kSequential, kLoop, kCrossSource };
  TieKind tie_kind(size_t t) const;
  // Median ground size of a keyframe pixel at its centre (m).
  double median_gsd_m() const;
  // keyframe k's ground (E, N) from its pixels, under its current pose, on its plane
  // z = ground_height_m.
  Eigen::Matrix3d ground_from_cam(size_t k) const;
  // The rangefinder's readings registered onto the map (mapper_heights.cc): the camera centre
  // interpolated between its source's keyframes (the map's placement, not the GPS), at the
  // telemetry's altitude, plus the range along the airframe's down axis. None in kImages, whose
  // map has no metric scale.
  std::vector<HeightSample> range_samples() const;
  // Every tie observation's reprojection error under the current poses and points (px): a point's
  // own two views, and the third views that carried points add; median, p95, max and the share
  // beyond 3 px of each.
  struct ReprojectionStats {
    int64_t own = 0, carried = 0, rejected = 0;  // observations of each; points left out
    double own_median_px = 0, own_p95_px = 0, own_max_px = 0, own_beyond_3px = 0;
    double carried_median_px = 0, carried_p95_px = 0, carried_max_px = 0, carried_beyond_3px = 0;
  };
  ReprojectionStats reprojection_stats() const;
  // The ground points the ties triangulate that reproject within max_px in both keyframes.
  std::vector<HeightSample> parallax_samples(double max_px = 2.0) const;
  // Denser ones for the height map (mapper_dense.cc), after the final solve: per tie kept, up to
  // `corners` corners of its older keyframe tracked into the other (Lucas-Kanade over the pair's
  // homography, there and back) and triangulated under the solved poses; kept where the rays cross
  // at 2 degrees or more, within 3 relief sigmas of the keyframe's plane, and reproject within
  // max_px (per detection shrink) in both. Not in the solve: heights only. Photos longer than
  // 1600 px are tracked decoded at 1/2, 1/4 or 1/8 of their size.
  std::vector<HeightSample> dense_parallax_samples(int corners, double max_px = 1.0,
                                                   ThreadPool* pool = nullptr) const;

 private:
  struct SourceTrack;
  bool wants_keyframe(SourceTrack& track, const MapFrameInput& f);
  void compare_slide(const MapKeyframe& kf, const MapFrameInput& f, const Eigen::Matrix3d& kf_from_now);
  PosePrior prior_for(const MapFrameInput& f) const;
  void place_first(MapKeyframe& kf, const MapFrameInput& f) const;
  void register_keyframe(size_t k, long predecessor, const Eigen::Matrix3d* pred_from_k,
                         const MapFrameInput& f);
  void place_by(size_t k, size_t b, const Eigen::Matrix3d& b_from_k);
  void place_fallback(size_t k, size_t p, const Eigen::Matrix3d* p_from_k, const MapFrameInput& f);
  void seed_points(size_t k);
  // False when the pair b_from_a contradicts keyframe a's telemetry (mapper_pairs.cc says how);
  // it may flag a's attitude instead.
  bool check_against_telemetry(size_t a, size_t b, const Eigen::Matrix3d& b_from_a);
  double max_disagreement_deg() const { return std::max(25.0, 5.0 * options_.yaw_sigma_deg); }
  struct PairMatches;
  void add_parallax_inliers(PairMatches& pm, double max_parallax_px, double shrink) const;
  // Re-measures a tie's points in b to a fraction of a pixel (mapper_pairs.cc): the heights the map
  // triangulates are only as good as the matches along the baseline.
  void refine_tie(TiePoints* tie, const Eigen::Matrix3d& b_from_a);
  const cv::Mat& grey_of(size_t k);
  PairMatches match_pair(size_t a, size_t b, const Eigen::Matrix3d& b_from_a_prior, bool brute_force) const;
  // Matches keyframe a with b (search region around b_from_a_prior, or all against all) and keeps
  // the RANSAC inliers as a tie (i = a, j = b). False, and nothing kept, below min_inliers.
  bool tie_pair(size_t a, size_t b, const Eigen::Matrix3d& b_from_a_prior, bool brute_force, int* inliers,
                Eigen::Matrix3d* b_from_a);
  // Earlier keyframes whose footprints overlap keyframe k's, best first (an unplaced k: the newest
  // placed keyframes of other sources).
  std::vector<size_t> map_neighbours(size_t k, size_t predecessor) const;
  // Solves the newest `window` keyframes (whole: every placed one), and the keyframes in `also`,
  // with at least min_iterations.
  PoseGraphReport solve_window(bool whole, int min_iterations = 0, const std::vector<size_t>& also = {});
  // Solves with the keyframes `moved` variable (sorted, unique) under options o.
  PoseGraphReport solve_moving(const std::vector<size_t>& moved, const PoseGraphOptions& o);
  // Solves every keyframe together over a share of the ties' points (relax_views_per_keyframe,
  // within a quarter of the final solve's memory bound); the points left out are put where their
  // rays then meet, not fitted.
  PoseGraphReport relax();
  void update_ground_heights(const std::vector<size_t>& keyframes);
  // Tie point q's reprojection errors in the tie's keyframes i and j under the current poses (px; a
  // non-finite point or projection: infinity).
  std::pair<double, double> point_errors_px(const TiePoints& tie, size_t q) const;
  // Marks the points of `ties` that stay far off their tie after a solve (reject_px); how many.
  // whole_ties (after the whole graph's solve): also every point of a tie whose median stays beyond
  // reject_px.
  int64_t reject_outliers(const std::vector<size_t>& ties, bool whole_ties = false);

  struct RangeReading {
    int source = 0;
    int64_t frame = 0;
    double range_m = 0.0;
    double altitude_m = 0.0;  // the telemetry's (NaN: none)
    Attitude attitude;
  };

  MapperOptions options_;
  LocalEnu enu_;
  std::vector<RangeReading> readings_;
  std::map<size_t, cv::Mat> grey_;  // the newest keyframes' grey images, for refine_tie
  std::vector<MapKeyframe> keyframes_;
  KeyframeStore store_;                           // keyframes_[k]'s picture and features
  mutable std::atomic<int64_t> store_errors_{0};  // store_errors(): counted from any thread
  std::vector<TiePoints> ties_;
  std::vector<std::vector<size_t>> ties_of_;  // per keyframe, the ties it is in
  std::vector<std::unique_ptr<SourceTrack>> tracks_;
  long last_whole_ = -1;  // the keyframe whose loop last re-solved the whole graph
  size_t next_relax_ = 0;  // the keyframe count at which relax() runs next
  MapperStats stats_;
};

}  // namespace skystitch
