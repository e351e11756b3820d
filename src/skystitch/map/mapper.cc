#include "skystitch/map/mapper.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <set>

#include <Eigen/Dense>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/geometry/rotation.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

// Per source: its last keyframe and how the frames since have moved from it.
struct Mapper::SourceTrack {
  long last_keyframe = -1;
  int64_t last_frame = -1;
  bool chain_valid = false;
  Eigen::Matrix3d kf_from_now = Eigen::Matrix3d::Identity();  // cam_keyframe_from_cam_now
};

namespace {

// The share of a's image that b_from_a puts inside b's image (0 when it folds).
double overlap_share(const Eigen::Matrix3d& b_from_a, int wa, int ha, int wb, int hb) {
  const Polygon a = rectangle(-0.5, -0.5, wa - 0.5, ha - 0.5);
  const Polygon in_b = transform_polygon(b_from_a, a);
  if (in_b.empty()) return 0.0;
  const double area = polygon_area(in_b);
  if (!(area > 0)) return 0.0;
  return polygon_area(clip_convex(in_b, rectangle(-0.5, -0.5, wb - 0.5, hb - 0.5))) / area;
}

// The pose a usable sample reports (MapFrameInput::has_telemetry says it is usable).
CameraPose telemetry_pose(const LocalEnu& enu, const TelemetrySample& t,
                          const Eigen::Matrix3d& body_from_camera) {
  CameraCalibration mounting;
  mounting.body_from_camera = body_from_camera;
  CameraPose pose;
  skystitch::telemetry_pose(enu, mounting, t, &pose);
  return pose;
}

}  // namespace

OptionProblems MapperOptions::check() const {
  return OptionProblems()
      .require(keyframe_overlap > 0.0 && keyframe_overlap < 1.0, "keyframe_overlap", keyframe_overlap,
               "must be in (0, 1)")
      .at_least("window", window, 2)
      .at_least("incremental_iterations", incremental_iterations, 1)
      .above("incremental_tolerance", incremental_tolerance, 0.0)
      .require(relax_growth == 0.0 || (relax_growth > 1.0 && relax_growth <= 100.0), "relax_growth",
               relax_growth, "must be 0 or in (1, 100]")
      .at_least("relax_first", relax_first, 2)
      .at_least("relax_views_per_keyframe", relax_views_per_keyframe, 10)
      .at_least("map_neighbours", map_neighbours, 0)
      .above("loop_seam_px", loop_seam_px, 0.0)
      .above("reject_px", reject_px, 0.0)
      .require(min_neighbour_overlap > 0.0 && min_neighbour_overlap < 1.0, "min_neighbour_overlap",
               min_neighbour_overlap, "must be in (0, 1)")
      .at_least("max_points_per_tie", max_points_per_tie, 8)
      .at_least("max_carried_per_tie", max_carried_per_tie, 0)
      .at_least("min_inliers", min_inliers, 8)
      .above("gps_sigma_m", gps_sigma_m, 0.0)
      .above("altitude_sigma_m", altitude_sigma_m, 0.0)
      .above("tilt_sigma_deg", tilt_sigma_deg, 0.0)
      .above("yaw_sigma_deg", yaw_sigma_deg, 0.0)
      .in_range("assumed_altitude_m", assumed_altitude_m, 0.1, 1e5)
      .in_range("jpeg_quality", jpeg_quality, 10.0, 100.0)
      .nested("match", match.check())
      .nested("ransac", ransac.check())
      .nested("graph", graph.check());
}

Mapper::Mapper(MapperOptions options, const LocalEnu& enu)
    : options_(std::move(options)),
      enu_(enu),
      store_(options_.keyframe_store),
      next_relax_(static_cast<size_t>(std::max(0, options_.relax_first))) {}
Mapper::~Mapper() = default;

std::shared_ptr<const KeyframeData> Mapper::keyframe_data(size_t k, bool keep) const {
  auto data = store_.get(k, keep);
  if (data) return data.value();
  if (store_errors_.fetch_add(1) == 0) spdlog::warn("{} (later ones are counted)", data.status().message());
  return nullptr;
}

Eigen::Matrix3d Mapper::ground_from_cam(size_t k) const {
  // The plane z = h is the plane z = 0 of a camera h lower.
  CameraPose pose = keyframes_[k].pose.camera_pose();
  pose.position.z() -= keyframes_[k].ground_height_m;
  return skystitch::ground_from_cam(keyframes_[k].camera_matrix, pose);
}

double Mapper::median_gsd_m() const {
  std::vector<double> g;
  for (const MapKeyframe& kf : keyframes_) {
    if (kf.state != KeyframeState::kUnplaced) g.push_back(kf.pose.p[2] / kf.camera_matrix(0, 0));
  }
  if (g.empty()) return 0.0;
  std::nth_element(g.begin(), g.begin() + static_cast<long>(g.size() / 2), g.end());
  return g[g.size() / 2];
}

bool Mapper::wants_keyframe(SourceTrack& track, const MapFrameInput& f) {
  if (track.last_keyframe < 0) return true;
  if (f.flow_valid && f.frame == track.last_frame + 1 && track.chain_valid) {
    track.kf_from_now = normalize_homography(track.kf_from_now * f.now_from_prev.inverse());
  } else {
    track.chain_valid = false;
  }
  const MapKeyframe& kf = keyframes_[static_cast<size_t>(track.last_keyframe)];
  Eigen::Matrix3d kf_from_now;
  if (track.chain_valid) {
    kf_from_now = track.kf_from_now;
    compare_slide(kf, f, kf_from_now);
  } else if (f.has_telemetry && kf.has_telemetry && options_.positioning != Positioning::kImages) {
    const CameraPose now = telemetry_pose(enu_, f.telemetry, f.body_from_camera);
    kf_from_now = normalize_homography(
        cam_from_ground(kf.camera_matrix, telemetry_pose(enu_, kf.telemetry, f.body_from_camera)) *
        skystitch::ground_from_cam(f.camera_matrix, now));
  } else {
    return true;  // nothing says how far it moved
  }
  return overlap_share(kf_from_now, f.image->cols, f.image->rows, kf.width, kf.height) <
         options_.keyframe_overlap;
}

// Telemetry against images for a frame the flow carries from its keyframe: how far the telemetry
// moved the view's centre since the keyframe, against how far the images moved it (a KLV camera
// that slides across the map while its pixels show one spot).
void Mapper::compare_slide(const MapKeyframe& kf, const MapFrameInput& f,
                           const Eigen::Matrix3d& kf_from_now) {
  if (!f.has_telemetry || !kf.has_telemetry || kf.state == KeyframeState::kUnplaced) return;
  const Eigen::Vector2d centre(0.5 * (f.image->cols - 1), 0.5 * (f.image->rows - 1));
  const Eigen::Matrix3d kf_tel =
      skystitch::ground_from_cam(kf.camera_matrix, telemetry_pose(enu_, kf.telemetry, f.body_from_camera));
  const Eigen::Matrix3d now_tel =
      skystitch::ground_from_cam(f.camera_matrix, telemetry_pose(enu_, f.telemetry, f.body_from_camera));
  const size_t k = static_cast<size_t>(&kf - keyframes_.data());
  const Eigen::Vector2d by_telemetry = apply_homography(now_tel, centre) - apply_homography(kf_tel, centre);
  const Eigen::Vector2d by_images =
      apply_homography(ground_from_cam(k), apply_homography(kf_from_now, centre)) -
      apply_homography(ground_from_cam(k), centre);
  const double slide = (by_telemetry - by_images).norm();
  if (std::isfinite(slide) && slide > stats_.telemetry_slide_m) {
    stats_.telemetry_slide_m = slide;
    stats_.telemetry_slide_source = f.source;
    stats_.telemetry_slide_frame = f.frame;
  }
}

PosePrior Mapper::prior_for(const MapFrameInput& f) const {
  PosePrior p;
  p.sigma_horizontal_m = options_.gps_sigma_m;
  p.sigma_altitude_m = options_.altitude_sigma_m;
  p.sigma_tilt_deg = options_.tilt_sigma_deg;
  p.sigma_yaw_deg = options_.yaw_sigma_deg;
  if (!f.has_telemetry || options_.positioning == Positioning::kImages) {
    p.nadir_sigma_deg = 5.0;  // survey cameras look down; holds the gauge's tilt
    return p;
  }
  const CameraPose pose = telemetry_pose(enu_, f.telemetry, f.body_from_camera);
  // GPS-denied: only where the map starts is known (the first keyframe's fix).
  p.horizontal = options_.positioning == Positioning::kGps || keyframes_.empty();
  p.en = pose.position.head<2>();
  p.altitude = true;
  p.up_m = pose.position.z();
  p.attitude = true;
  p.enu_from_cam = pose.enu_from_cam;
  return p;
}

void Mapper::place_first(MapKeyframe& kf, const MapFrameInput& f) const {
  if (f.has_telemetry && options_.positioning != Positioning::kImages) {
    kf.pose = MapPose::from(telemetry_pose(enu_, f.telemetry, f.body_from_camera));
    kf.state = KeyframeState::kTelemetry;
    return;
  }
  if (!keyframes_.empty()) return;  // a further source with nothing to place it by: unplaced until tied
  CameraPose pose;
  pose.position = {0.0, 0.0, options_.assumed_altitude_m};
  pose.enu_from_cam = enu_from_camera(Attitude{0.0, 0.0, 0.0}, default_body_from_camera());
  kf.pose = MapPose::from(pose);
  kf.state = KeyframeState::kRegistered;  // the map's origin by definition
}

Result<bool> Mapper::add(const MapFrameInput& f) {
  ++stats_.frames;
  if (f.image == nullptr || f.image->empty() || f.image->type() != CV_8UC3 || f.features == nullptr ||
      f.features->image_width != f.image->cols || f.features->image_height != f.image->rows || f.source < 0) {
    ++stats_.dropped;
    return Status::error("map: frame " + std::to_string(f.frame) + " of source " + std::to_string(f.source) +
                         " has no BGR image or features that do not fit it");
  }
  if (static_cast<size_t>(f.source) >= tracks_.size()) tracks_.resize(static_cast<size_t>(f.source) + 1);
  if (!tracks_[static_cast<size_t>(f.source)])
    tracks_[static_cast<size_t>(f.source)] = std::make_unique<SourceTrack>();
  SourceTrack& track = *tracks_[static_cast<size_t>(f.source)];
  const TelemetrySample& t = f.telemetry;
  if (std::isfinite(t.range_m) && t.range_m > 0.0 && std::isfinite(t.attitude.roll_deg) &&
      std::isfinite(t.attitude.pitch_deg) && std::isfinite(t.attitude.yaw_deg)) {
    readings_.push_back({f.source, f.frame, t.range_m, t.alt_agl_m, t.attitude});
    ++stats_.range_readings;
  }
  const bool key = wants_keyframe(track, f);
  track.last_frame = f.frame;
  if (!key) return false;

  const size_t k = keyframes_.size();
  MapKeyframe kf;
  kf.source = f.source;
  kf.frame = f.frame;
  kf.t_us = f.t_us;
  kf.width = f.image->cols;
  kf.height = f.image->rows;
  kf.camera_matrix = f.camera_matrix;
  kf.has_telemetry = f.has_telemetry;
  kf.telemetry = f.telemetry;
  kf.prior = prior_for(f);
  kf.terrain = f.terrain;
  kf.feature_count = static_cast<int>(f.features->size());
  kf.detect_scale = f.features->detect_scale;
  KeyframeData data;
  data.features = *f.features;
  cv::imencode(".jpg", *f.image, data.jpeg,
               {cv::IMWRITE_JPEG_QUALITY, static_cast<int>(options_.jpeg_quality)});
  data.jpeg.shrink_to_fit();
  if (Status s = store_.add(std::move(data)); !s && store_errors_.fetch_add(1) == 0)
    spdlog::warn("{}: kept in memory (later ones are counted)", s.message());
  if (options_.refine_ties) {
    cv::cvtColor(*f.image, grey_[k], cv::COLOR_BGR2GRAY);
    while (grey_.size() > 16) grey_.erase(grey_.begin());
  }
  const long predecessor = track.last_keyframe;
  const Eigen::Matrix3d chain = track.kf_from_now;
  const bool chain_valid = track.chain_valid && predecessor >= 0;
  if (predecessor < 0) place_first(kf, f);
  keyframes_.push_back(std::move(kf));
  ties_of_.emplace_back();
  ++stats_.keyframes;
  track.last_keyframe = static_cast<long>(k);
  track.kf_from_now = Eigen::Matrix3d::Identity();
  track.chain_valid = true;
  register_keyframe(k, predecessor, chain_valid ? &chain : nullptr, f);
  return true;
}

void Mapper::register_keyframe(size_t k, long predecessor, const Eigen::Matrix3d* pred_from_k,
                               const MapFrameInput& f) {
  MapKeyframe& kf = keyframes_[k];
  const Stopwatch match_watch;
  if (predecessor >= 0) {
    const size_t p = static_cast<size_t>(predecessor);
    // The search region from the flow; else from the predecessor's pose and this frame's telemetry.
    Eigen::Matrix3d p_from_k = Eigen::Matrix3d::Identity();
    bool known = pred_from_k != nullptr;
    if (known) {
      p_from_k = *pred_from_k;
    } else if (f.has_telemetry && options_.positioning == Positioning::kGps) {
      p_from_k =
          cam_from_ground(keyframes_[p].camera_matrix, keyframes_[p].pose.camera_pose()) *
          skystitch::ground_from_cam(kf.camera_matrix, telemetry_pose(enu_, f.telemetry, f.body_from_camera));
      known = true;
    }
    Eigen::Matrix3d model;
    if (tie_pair(k, p, p_from_k, !known, &kf.predecessor_inliers, &model)) {
      place_by(k, p, model);
      kf.state = KeyframeState::kRegistered;
    } else {
      place_fallback(k, p, known ? &p_from_k : nullptr, f);
    }
  }
  int best_inliers = 0;
  const bool unplaced = kf.state == KeyframeState::kUnplaced;
  for (size_t n : map_neighbours(k, predecessor >= 0 ? static_cast<size_t>(predecessor) : k)) {
    int inliers = 0;
    const Eigen::Matrix3d n_from_k =
        cam_from_ground(keyframes_[n].camera_matrix, keyframes_[n].pose.camera_pose()) * ground_from_cam(k);
    Eigen::Matrix3d model;
    if (!tie_pair(k, n, n_from_k, unplaced, &inliers, &model)) continue;
    ++kf.map_ties;
    // A keyframe its predecessor could not place takes its place from the map.
    if (kf.state != KeyframeState::kRegistered && inliers > best_inliers) {
      best_inliers = inliers;
      place_by(k, n, model);
      kf.state = KeyframeState::kRegistered;
    }
  }
  if (kf.state == KeyframeState::kUnplaced) ++stats_.telemetry_fallbacks;
  seed_points(k);
  stats_.match_s += match_watch.elapsed_s();
  std::vector<size_t> loop_ties;
  for (size_t t : ties_of_[k]) {
    const size_t other = static_cast<size_t>(ties_[t].j);
    if (other + static_cast<size_t>(options_.window) < k) loop_ties.push_back(t);
  }
  if (!loop_ties.empty()) ++stats_.loops;
  const Stopwatch solve_watch;
  // The window moves with the earlier keyframes its newest one's loops reach. Held fixed, an earlier
  // strip's keyframes keep what little their own windows left unsettled between them; each strip was
  // fitted to the last one's and the strain grew strip by strip (from the ninth strip of
  // bench/map_cost.sh's survey, window solves ran to their iteration cap with their loop ties left
  // at 0.5-1.4 px, against under 0.2 before). Moved, they take it up where it shows. At most
  // map_neighbours more keyframes: the solve stays bounded as the map grows.
  std::vector<size_t> reached;
  if (options_.move_loop_ends)
    for (size_t t : loop_ties) reached.push_back(static_cast<size_t>(ties_[t].j));
  solve_window(false, 0, reached);
  // A loop whose seam the window could not close re-solves its region too: the window and the
  // keyframes within a window either side of each earlier end, at most once per window of keyframes
  // (a strip running along an earlier one ties to it at every keyframe). A bounded region keeps the
  // cost per frame flat as the map grows; finish() solves the whole graph.
  double worst = 0.0;
  for (size_t t : loop_ties) worst = std::max(worst, tie_residual_px(t));
  if (worst > options_.loop_seam_px &&
      (last_whole_ < 0 || k >= static_cast<size_t>(last_whole_ + options_.window))) {
    last_whole_ = static_cast<long>(k);
    ++stats_.whole_solves;
    std::set<size_t> region;
    const size_t w = static_cast<size_t>(options_.window);
    for (size_t t : loop_ties) {
      const size_t j = static_cast<size_t>(ties_[t].j);
      for (size_t q = j > w ? j - w : 0; q <= std::min(keyframes_.size() - 1, j + w); ++q) region.insert(q);
      if (region.size() > 4 * w) break;
    }
    solve_window(false, 0, std::vector<size_t>(region.begin(), region.end()));
  }
  reject_outliers(ties_of_[k]);
  // What the windows left unsettled between strips, settled over the whole map at geometrically
  // growing intervals (MapperOptions::relax_growth).
  if (options_.relax_growth > 1.0) {
    if (keyframes_.size() >= next_relax_) {
      relax();
      next_relax_ = std::max(keyframes_.size() + static_cast<size_t>(options_.window),
                             static_cast<size_t>(std::ceil(keyframes_.size() * options_.relax_growth)));
    }
  }
  stats_.solve_s += solve_watch.elapsed_s();
}

long Mapper::last_keyframe_of(int source) const {
  if (source < 0 || static_cast<size_t>(source) >= tracks_.size() || !tracks_[static_cast<size_t>(source)])
    return -1;
  return tracks_[static_cast<size_t>(source)]->last_keyframe;
}

// Keyframe k placed through b_from_k, a homography to a placed keyframe b.
void Mapper::place_by(size_t k, size_t b, const Eigen::Matrix3d& b_from_k) {
  CameraPose pose;
  if (pose_from_ground_homography(keyframes_[k].camera_matrix, ground_from_cam(b) * b_from_k, &pose)) {
    keyframes_[k].pose = MapPose::from(pose);
  }
}

// No tie to the predecessor: the telemetry's pose where there is one (kGps: all of it; kDenied:
// attitude and altitude, the position carried on from the predecessor by the flow or held), else
// the flow's, else the predecessor's own (and the map's neighbours may still place it).
void Mapper::place_fallback(size_t k, size_t p, const Eigen::Matrix3d* p_from_k, const MapFrameInput& f) {
  MapKeyframe& kf = keyframes_[k];
  if (p_from_k)
    place_by(k, p, *p_from_k);
  else
    kf.pose = keyframes_[p].pose;
  if (f.has_telemetry && options_.positioning != Positioning::kImages) {
    const MapPose t = MapPose::from(telemetry_pose(enu_, f.telemetry, f.body_from_camera));
    const int first = options_.positioning == Positioning::kGps ? 0 : 2;
    for (int q = first; q < 6; ++q) kf.pose.p[static_cast<size_t>(q)] = t.p[static_cast<size_t>(q)];
    kf.state = KeyframeState::kTelemetry;
  } else if (p_from_k) {
    kf.state = KeyframeState::kTelemetry;  // the flow's placement: no tie, but image evidence
  }
}

std::optional<Eigen::Vector3d> rays_meet(const MapKeyframe& a, const Eigen::Vector2d& x_a,
                                         const MapKeyframe& b, const Eigen::Vector2d& x_b, double min_sin2) {
  return rays_meet(a.camera_matrix, a.pose, x_a, b.camera_matrix, b.pose, x_b, min_sin2);
}

namespace {

// Where the rays of x_a in a and x_b in b pass closest (rays_meet): a ground point's start over
// relief. Where they are nearly parallel or meet behind a camera, where b's ray meets b's plane.
std::array<double, 3> triangulate(const MapKeyframe& a, const Eigen::Vector2d& x_a, const MapKeyframe& b,
                                  const Eigen::Vector2d& x_b) {
  const auto p = rays_meet(a, x_a, b, x_b, 1e-6);
  // A wild intersection (a false match that slipped through) starts on the plane instead.
  if (p &&
      std::abs(p->z() - b.ground_height_m) < 0.5 * std::max(b.pose.centre().z() - b.ground_height_m, 1.0))
    return {p->x(), p->y(), p->z()};
  MapPose lowered = b.pose;
  lowered.p[2] -= b.ground_height_m;
  std::array<double, 3> g = ground_point(b.camera_matrix, lowered, x_b);
  g[2] += b.ground_height_m;
  return g;
}

}  // namespace

void Mapper::seed_points(size_t k) {
  for (size_t t : ties_of_[k]) {
    TiePoints& tie = ties_[t];
    if (!tie.points.empty()) continue;
    const MapKeyframe& newer = keyframes_[static_cast<size_t>(tie.i)];
    const MapKeyframe& older = keyframes_[static_cast<size_t>(tie.j)];
    for (size_t q = 0; q < tie.xj.size(); ++q) {
      if (tie.carried(q))
        tie.points.push_back(
            ties_[static_cast<size_t>(tie.same_as[q][0])].points[static_cast<size_t>(tie.same_as[q][1])]);
      else
        tie.points.push_back(triangulate(newer, tie.xi[q], older, tie.xj[q]));
    }
  }
}

}  // namespace skystitch
