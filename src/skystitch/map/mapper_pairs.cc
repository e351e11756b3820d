// The mapper's pairs: matching two keyframes into a tie, finding a keyframe's neighbours in the
// map, and blending the placed keyframes (mapper.h).
#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/estimate/homography_estimator.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/map/mapper.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

namespace {

// At most `keep` of the inliers, spread over a's image: a 10 x 10 grid of cells, taken round robin.
std::vector<size_t> spread(const std::vector<Eigen::Vector2d>& src, const std::vector<size_t>& inliers,
                           int width, int height, int keep) {
  if (static_cast<int>(inliers.size()) <= keep) return inliers;
  constexpr int kCells = 10;
  std::vector<std::vector<size_t>> cells(kCells * kCells);
  for (size_t i : inliers) {
    const int cx = std::clamp(static_cast<int>(src[i].x() * kCells / std::max(1, width)), 0, kCells - 1);
    const int cy = std::clamp(static_cast<int>(src[i].y() * kCells / std::max(1, height)), 0, kCells - 1);
    cells[static_cast<size_t>(cy * kCells + cx)].push_back(i);
  }
  std::vector<size_t> out;
  for (size_t round = 0; static_cast<int>(out.size()) < keep; ++round) {
    bool any = false;
    for (const auto& cell : cells) {
      if (round < cell.size() && static_cast<int>(out.size()) < keep) {
        out.push_back(cell[round]);
        any = true;
      }
    }
    if (!any) break;
  }
  return out;
}

// The ground footprint of a keyframe under its pose; empty when it sees the horizon.
Polygon footprint(const Eigen::Matrix3d& ground_from_cam, int width, int height) {
  return transform_polygon(ground_from_cam, rectangle(-0.5, -0.5, width - 0.5, height - 0.5));
}

}  // namespace

// The matches of a with b and their RANSAC model: the search region around b_from_a_prior (its
// radius in full-image pixels, so scaled with the detection shrink), or all against all.
struct Mapper::PairMatches {
  std::vector<Eigen::Vector2d> src, dst;
  RansacReport<Eigen::Matrix3d> ransac;
};

Mapper::PairMatches Mapper::match_pair(size_t a, size_t b, const Eigen::Matrix3d& b_from_a_prior,
                                       bool brute_force) const {
  const FeatureSet& fa = keyframes_[a].features;
  const FeatureSet& fb = keyframes_[b].features;
  const double shrink = std::max<double>({1.0, fa.detect_scale, fb.detect_scale});
  PairMatches pm;
  MatchReport m;
  if (brute_force || !b_from_a_prior.allFinite()) {
    m = match_brute_force(fa, fb, options_.match);
  } else {
    MatchOptions mo = options_.match;
    mo.radius_px *= shrink;
    const FeatureGrid grid(fb, mo.grid_cols, mo.grid_rows);
    m = match_search_region(fa, grid, b_from_a_prior, mo);
  }
  for (const FeatureMatch& fm : m.matches) {
    pm.src.emplace_back(fa.keypoints[static_cast<size_t>(fm.a)].x, fa.keypoints[static_cast<size_t>(fm.a)].y);
    pm.dst.emplace_back(fb.keypoints[static_cast<size_t>(fm.b)].x, fb.keypoints[static_cast<size_t>(fm.b)].y);
  }
  if (static_cast<int>(pm.src.size()) < options_.min_inliers) return pm;
  RansacOptions ro = options_.ransac;
  ro.inlier_threshold_px *= shrink;  // features found on a shrunk image are only as precise as its pixels
  ro.random_seed = ransac_detail::mix(ro.random_seed, a * 1000003u + b);
  const HomographyEstimator estimator(&pm.src, &pm.dst);
  pm.ransac = ransac(estimator, ro);
  spdlog::debug("map: keyframes {}-{}: {} matches{}, {} inliers", a, b, pm.src.size(),
                brute_force ? " (all pairs)" : "", pm.ransac.inliers);
  return pm;
}

// Images and telemetry check each other. A pair that turns keyframe a far from its reported
// orientation is a false match (repetitive ground) unless it also puts a where its GPS says: then
// the attitude is what is wrong (a compass or gimbal yaw 180 degrees off, as over one strip of the
// Brighton survey), and a's orientation prior is dropped, the disagreement logged with its size.
bool Mapper::check_against_telemetry(size_t a, size_t b, const Eigen::Matrix3d& b_from_a) {
  MapKeyframe& ka = keyframes_[a];
  if (!ka.prior.attitude || ka.attitude_flagged || keyframes_[b].state == KeyframeState::kUnplaced)
    return true;
  CameraPose implied;
  if (!pose_from_ground_homography(ka.camera_matrix, ground_from_cam(b) * b_from_a, &implied)) return false;
  const double off_deg = Eigen::AngleAxisd(ka.prior.enu_from_cam.transpose() * implied.enu_from_cam).angle() *
                         180.0 / 3.14159265358979;
  if (off_deg <= max_disagreement_deg()) return true;
  const double off_m = ka.prior.horizontal ? (implied.position.head<2>() - ka.prior.en).norm() : 1e9;
  if (off_m > std::max(10.0, 3.0 * ka.prior.sigma_horizontal_m)) {
    spdlog::debug(
        "map: keyframes {}-{}: the pair turns {} {:.0f} deg from its telemetry and puts it {:.1f} m from "
        "its GPS: not tied",
        a, b, a, off_deg, off_m);
    return false;
  }
  ka.attitude_flagged = true;
  ka.attitude_disagreement_deg = off_deg;
  ka.prior.sigma_yaw_deg = 180.0;
  ++stats_.attitude_flagged;
  if (stats_.attitude_flagged == 1 || spdlog::should_log(spdlog::level::debug))
    spdlog::info(
        "map: source {} frame {}: its images turn it {:.0f} deg from its reported attitude where its GPS "
        "agrees ({:.1f} m): its heading is taken from the images (later keyframes are counted)",
        ka.source, ka.frame, off_deg, off_m);
  return true;
}

bool Mapper::tie_pair(size_t a, size_t b, const Eigen::Matrix3d& b_from_a_prior, bool brute_force,
                      int* inliers, Eigen::Matrix3d* b_from_a) {
  *inliers = 0;
  if (keyframes_[a].features.size() < 4 || keyframes_[b].features.size() < 4) return false;
  PairMatches pm = match_pair(a, b, b_from_a_prior, brute_force);
  auto good = [&] { return pm.ransac.success && pm.ransac.inliers >= options_.min_inliers; };
  // A search region that found too little (a GPS or compass far off) gets one pass over all pairs.
  if (!good() && !brute_force) pm = match_pair(a, b, b_from_a_prior, true);
  if (!good()) {
    ++stats_.rejected_pairs;
    return false;
  }
  if (!check_against_telemetry(a, b, pm.ransac.model)) {
    ++stats_.rejected_pairs;
    ++stats_.contradicting_pairs;
    return false;
  }
  const std::vector<Eigen::Vector2d>& src = pm.src;
  const std::vector<Eigen::Vector2d>& dst = pm.dst;
  const RansacReport<Eigen::Matrix3d>& r = pm.ransac;
  std::vector<size_t> in;
  for (size_t i = 0; i < r.inlier_mask.size(); ++i) {
    if (r.inlier_mask[i]) in.push_back(i);
  }
  TiePoints tie;
  tie.i = static_cast<int>(a);
  tie.j = static_cast<int>(b);
  for (size_t i : spread(src, in, keyframes_[a].width, keyframes_[a].height, options_.max_points_per_tie)) {
    tie.xi.push_back(src[i]);
    tie.xj.push_back(dst[i]);
  }
  ties_of_[a].push_back(ties_.size());
  ties_of_[b].push_back(ties_.size());
  ties_.push_back(std::move(tie));
  ++stats_.ties;
  *inliers = r.inliers;
  *b_from_a = r.model;
  return true;
}

std::vector<size_t> Mapper::map_neighbours(size_t k, size_t predecessor) const {
  std::vector<size_t> out;
  if (options_.map_neighbours == 0) return out;
  const MapKeyframe& kf = keyframes_[k];
  if (kf.state == KeyframeState::kUnplaced) {
    for (size_t n = k; n-- > 0 && static_cast<int>(out.size()) < options_.map_neighbours;) {
      if (keyframes_[n].source != kf.source && keyframes_[n].state != KeyframeState::kUnplaced)
        out.push_back(n);
    }
    return out;
  }
  const Polygon mine = footprint(ground_from_cam(k), kf.width, kf.height);
  if (mine.empty()) return out;
  const double my_area = polygon_area(mine);
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& v : mine) centre += v / static_cast<double>(mine.size());
  double radius = 0.0;
  for (const Eigen::Vector2d& v : mine) radius = std::max(radius, (v - centre).norm());
  std::vector<std::pair<double, size_t>> ranked;
  for (size_t n = 0; n < k; ++n) {
    const MapKeyframe& other = keyframes_[n];
    if (n == predecessor || other.state == KeyframeState::kUnplaced) continue;
    // A quick distance test first: the camera centres against both footprints' reach.
    const Eigen::Vector2d d = other.pose.centre().head<2>() - kf.pose.centre().head<2>();
    if (d.norm() > 2.5 * radius + 2.0 * std::abs(kf.pose.p[2] - other.pose.p[2])) continue;
    const Polygon theirs = footprint(ground_from_cam(n), other.width, other.height);
    if (theirs.empty()) continue;
    const double shared = polygon_area(clip_convex(mine, theirs));
    const double share = shared / std::max(1e-9, std::min(my_area, polygon_area(theirs)));
    if (share >= options_.min_neighbour_overlap) ranked.emplace_back(share, n);
  }
  std::sort(ranked.begin(), ranked.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
  for (const auto& [share, n] : ranked) {
    if (static_cast<int>(out.size()) >= options_.map_neighbours) break;
    out.push_back(n);
  }
  return out;
}

double Mapper::tie_residual_px(size_t t) const {
  const TiePoints& tie = ties_[t];
  const MapKeyframe& a = keyframes_[static_cast<size_t>(tie.i)];
  const MapKeyframe& b = keyframes_[static_cast<size_t>(tie.j)];
  const Eigen::Matrix3d ga = ground_from_cam(static_cast<size_t>(tie.i));
  const Eigen::Matrix3d gb = ground_from_cam(static_cast<size_t>(tie.j));
  const double gsd = std::max(1e-9, (b.pose.p[2] - b.ground_height_m) / b.camera_matrix(0, 0));
  std::vector<double> r;
  for (size_t m = 0; m < tie.xi.size(); ++m)
    r.push_back((apply_homography(ga, tie.xi[m]) - apply_homography(gb, tie.xj[m])).norm() / gsd);
  (void)a;
  return median(r);
}

Mapper::TieKind Mapper::tie_kind(size_t t) const {
  const TiePoints& tie = ties_[t];
  if (keyframes_[static_cast<size_t>(tie.i)].source != keyframes_[static_cast<size_t>(tie.j)].source)
    return TieKind::kCrossSource;
  return std::abs(tie.i - tie.j) > options_.window ? TieKind::kLoop : TieKind::kSequential;
}

Status Mapper::compose(TileMap* map, const Eigen::Vector2d& origin_en, double gsd_m, int* failed,
                       std::vector<double>* blend_ms) const {
  if (!(gsd_m > 0)) return Status::error("map: the map's ground sample distance must be positive");
  Eigen::Matrix3d map_from_ground;
  map_from_ground << 1.0 / gsd_m, 0, -origin_en.x() / gsd_m, 0, -1.0 / gsd_m, origin_en.y() / gsd_m, 0, 0, 1;
  int bad = 0;
  for (size_t k = 0; k < keyframes_.size(); ++k) {
    const MapKeyframe& kf = keyframes_[k];
    if (kf.state == KeyframeState::kUnplaced) continue;
    const Stopwatch watch;
    cv::Mat image;
    try {
      image = cv::imdecode(kf.jpeg, cv::IMREAD_COLOR);
    } catch (const cv::Exception&) {
    }
    if (image.empty()) {
      ++bad;
      continue;
    }
    Status s = map->blend(image, map_from_ground * ground_from_cam(k));
    if (!s) {
      // TileMap refuses a frame with "map blend: ..."; anything else is the map's own failure
      // (its memory bound, its spill directory), which stops the composition.
      if (s.message().rfind("map blend: ", 0) != 0) return s;
      ++bad;
    }
    if (blend_ms) blend_ms->push_back(watch.elapsed_ms());
  }
  if (failed) *failed = bad;
  return Status();
}

}  // namespace skystitch
