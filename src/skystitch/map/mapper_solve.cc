// The mapper's solves (mapper.h): the incremental window, the loop regions and the final whole
// graph, and the tie points each solve leaves out.
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <spdlog/spdlog.h>

#include "skystitch/map/mapper.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

int64_t Mapper::tie_bytes() const {
  size_t b = ties_.capacity() * sizeof(TiePoints);
  for (const TiePoints& t : ties_)
    b += (t.xi.capacity() + t.xj.capacity()) * sizeof(Eigen::Vector2d) +
         t.points.capacity() * sizeof(t.points[0]) + t.same_as.capacity() * sizeof(t.same_as[0]) +
         t.rejected.capacity();
  for (const auto& of : ties_of_) b += of.capacity() * sizeof(size_t);
  return static_cast<int64_t>(b);
}

void Mapper::update_ground_heights(const std::vector<size_t>& keyframes) {
  for (size_t k : keyframes) {
    std::vector<double> z;
    for (size_t t : ties_of_[k]) {
      for (size_t q = 0; q < ties_[t].points.size(); ++q)
        if (!ties_[t].is_rejected(q)) z.push_back(ties_[t].points[q][2]);
    }
    if (!z.empty()) keyframes_[k].ground_height_m = median(z);
  }
}

std::pair<double, double> Mapper::point_errors_px(const TiePoints& tie, size_t q) const {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const Eigen::Vector3d p(tie.points[q][0], tie.points[q][1], tie.points[q][2]);
  if (!p.allFinite()) return {kInf, kInf};
  const MapKeyframe& a = keyframes_[static_cast<size_t>(tie.i)];
  const MapKeyframe& b = keyframes_[static_cast<size_t>(tie.j)];
  const double ra = (reproject(a.camera_matrix, a.pose, p) - tie.xi[q]).norm();
  const double rb = (reproject(b.camera_matrix, b.pose, p) - tie.xj[q]).norm();
  return {std::isfinite(ra) ? ra : kInf, std::isfinite(rb) ? rb : kInf};
}

int64_t Mapper::reject_outliers(const std::vector<size_t>& ties, bool whole_ties) {
  int64_t rejected = 0;
  for (size_t t : ties) {
    TiePoints& tie = ties_[t];
    const MapKeyframe& a = keyframes_[static_cast<size_t>(tie.i)];
    const MapKeyframe& b = keyframes_[static_cast<size_t>(tie.j)];
    if (a.state == KeyframeState::kUnplaced || b.state == KeyframeState::kUnplaced) continue;
    std::vector<double> r(tie.points.size(), 0.0);
    for (size_t q = 0; q < tie.points.size(); ++q) {
      const auto [ra, rb] = point_errors_px(tie, q);
      r[q] = std::isfinite(ra) && std::isfinite(rb) ? std::max(ra, rb) : 1e9;
    }
    if (r.empty()) continue;
    const double shrink = std::max<double>({1.0, a.detect_scale, b.detect_scale});
    // After the whole graph's solve, a tie it cannot fit as a whole is a false match.
    const double limit = whole_ties && median(r) > options_.reject_px * shrink
                             ? 0.0
                             : std::max(options_.reject_px * shrink, 4.0 * median(r));
    tie.rejected.resize(tie.points.size(), 0);
    for (size_t q = 0; q < r.size(); ++q) {
      if (tie.rejected[q] || r[q] <= limit) continue;
      tie.rejected[q] = 1;
      ++rejected;
    }
  }
  stats_.rejected_points += rejected;
  return rejected;
}

PoseGraphReport Mapper::solve_window(bool whole, int min_iterations, const std::vector<size_t>& also) {
  const size_t n = keyframes_.size();
  if (n == 0) return PoseGraphReport{};
  const size_t first = whole ? 0 : n - std::min(n, static_cast<size_t>(options_.window));
  std::vector<size_t> moved;
  for (size_t k = first; k < n; ++k) moved.push_back(k);
  for (size_t k : also)
    if (k < first) moved.push_back(k);
  std::sort(moved.begin(), moved.end());
  moved.erase(std::unique(moved.begin(), moved.end()), moved.end());
  PoseGraphOptions o = options_.graph;
  o.max_iterations = whole ? std::max(o.max_iterations, min_iterations) : options_.incremental_iterations;
  if (!whole) o.function_tolerance = options_.incremental_tolerance;
  return solve_moving(moved, o);
}

PoseGraphReport Mapper::solve_moving(const std::vector<size_t>& moved, const PoseGraphOptions& o) {
  const size_t n = keyframes_.size();
  std::vector<bool> variable(n, false);
  std::vector<size_t> use;
  std::vector<char> used(ties_.size(), 0);
  for (size_t k : moved) {
    if (keyframes_[k].state == KeyframeState::kUnplaced) continue;  // an unplaced keyframe has no ties
    variable[k] = true;
    for (size_t t : ties_of_[k]) {
      if (!used[t]) use.push_back(t);
      used[t] = 1;
    }
  }
  // The gauge without telemetry: the first keyframe stays where it was put.
  if (!keyframes_[0].prior.horizontal) variable[0] = false;
  std::vector<MapPose> poses(n);
  std::vector<PosePrior> priors(n);
  std::vector<Eigen::Matrix3d> k_mats(n);
  for (size_t k = 0; k < n; ++k) {
    poses[k] = keyframes_[k].pose;
    priors[k] = keyframes_[k].prior;
    k_mats[k] = keyframes_[k].camera_matrix;
  }
  const PoseGraphReport r = solve_pose_graph(&poses, priors, k_mats, variable, &ties_, use, o);
  spdlog::debug("map: solve at keyframe {}: {} keyframes moved, {} ties, {} views, {} iterations, {:.1f} ms",
                n - 1, moved.size(), use.size(), r.views, r.iterations, r.seconds * 1e3);
  for (size_t k : moved) keyframes_[k].pose = poses[k];
  update_ground_heights(moved);
  stats_.last_rms_px = r.rms_px;
  stats_.solve_view_iterations += r.views * r.iterations;
  stats_.solve_iterations += r.iterations;
  return r;
}

PoseGraphReport Mapper::relax() {
  const size_t n = keyframes_.size();
  std::vector<size_t> moved(n);
  for (size_t k = 0; k < n; ++k) moved[k] = k;
  PoseGraphOptions o = options_.graph;
  o.max_iterations = options_.incremental_iterations;
  o.function_tolerance = options_.incremental_tolerance;
  const int64_t budget = static_cast<int64_t>(n) * options_.relax_views_per_keyframe * kSolveBytesPerView;
  o.max_memory_bytes = o.max_memory_bytes > 0 ? std::min(o.max_memory_bytes / 4, budget) : budget;
  o.fit_left_out = false;
  const Stopwatch watch;
  const PoseGraphReport r = solve_moving(moved, o);
  ++stats_.relaxations;
  stats_.relax_s += watch.elapsed_s();
  spdlog::debug(
      "map: relaxed all {} keyframes over {} views (the other points put where their rays meet), {} "
      "iterations, {:.1f} ms",
      n, r.views, r.iterations, watch.elapsed_s() * 1e3);
  return r;
}

PoseGraphReport Mapper::finish() {
  const Stopwatch watch;
  PoseGraphReport r = solve_window(true, 100);
  std::vector<size_t> all(ties_.size());
  for (size_t t = 0; t < all.size(); ++t) all[t] = t;
  if (reject_outliers(all, true) > 0) r = solve_window(true, 100);
  stats_.solve_s += watch.elapsed_s();
  return r;
}

}  // namespace skystitch
