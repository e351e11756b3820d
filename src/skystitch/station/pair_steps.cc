// GroundStation::estimate()'s pair steps: candidate pairs, matching, RANSAC with the support checks,
// the sub-pixel stage, the tilt check, and recovery of failed pairs from flow.
#include <algorithm>
#include <utility>

#include <Eigen/Dense>

#include "skystitch/estimate/homography_estimator.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/station/estimate_work.h"

namespace skystitch {

namespace {

// Sample points of the overlap of a with b (pixels of a) under b_from_a: a 5 x 5 grid over it.
std::vector<Eigen::Vector2d> overlap_samples(const Eigen::Matrix3d& b_from_a, int wa, int ha, int wb, int hb) {
  const Polygon overlap =
      clip_convex(rectangle(0, 0, wa - 1, ha - 1), transform_polygon(b_from_a.inverse(), rectangle(0, 0, wb - 1, hb - 1)));
  std::vector<Eigen::Vector2d> pts;
  if (overlap.empty()) return pts;
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (const Eigen::Vector2d& p : overlap) {
    x0 = std::min(x0, p.x()), y0 = std::min(y0, p.y()), x1 = std::max(x1, p.x()), y1 = std::max(y1, p.y());
  }
  constexpr int kGrid = 5;
  for (int r = 0; r < kGrid; ++r) {
    for (int c = 0; c < kGrid; ++c) {
      const Eigen::Vector2d p(x0 + (x1 - x0) * (c + 0.5) / kGrid, y0 + (y1 - y0) * (r + 0.5) / kGrid);
      if (convex_contains(overlap, p)) pts.push_back(p);
    }
  }
  if (pts.size() < 4) pts = overlap;
  return pts;
}

// The alignment constraint of a pair (measured or predicted) between packets pa and pb.
PairConstraint constraint_of(const PairResult& pr, const FramePacket& pa, const FramePacket& pb, double weight,
                             bool predicted) {
  PairConstraint c;
  c.a = pr.a;
  c.b = pr.b;
  c.b_from_a = pr.b_from_a;
  c.points_a = overlap_samples(pr.b_from_a, pa.image.cols, pa.image.rows, pb.image.cols, pb.image.rows);
  c.weight = weight;
  c.predicted = predicted;
  return c;
}

}  // namespace

void GroundStation::select_pairs(Work& w) const {
  std::vector<SourceFootprint> footprints(w.n);
  for (int s = 0; s < w.n; ++s) {
    const FramePacket* p = w.set.packets[s];
    if (p != nullptr) footprints[s] = {w.search_valid[s] != 0, w.search[s], p->image.cols, p->image.rows};
  }
  const GroundStationOptions& o = options_;
  w.candidates = strongest_pairs(candidate_pairs(footprints, o.min_pair_overlap, o.prior_sigma_m / canvas_.gsd_m),
                                 o.max_pairs_per_source);
  w.out.pairs.resize(w.candidates.size());
  w.matches.assign(w.candidates.size(), {});
  w.out.steps.candidate_pairs = static_cast<int>(w.candidates.size());
}

void GroundStation::match_pairs(Work& w) const {
  const GroundStationOptions& o = options_;
  std::vector<FeatureGrid> grids(w.n);
  parallel_for(pool_, w.n, [&](size_t s) {
    if (w.features[s].size() > 0) grids[s] = FeatureGrid(w.features[s], o.match.grid_cols, o.match.grid_rows);
  });
  parallel_for(pool_, w.candidates.size(), [&](size_t k) {
    const CandidatePair& c = w.candidates[k];
    PairResult& pr = w.out.pairs[k];
    pr.a = c.a;
    pr.b = c.b;
    pr.predicted_overlap = c.overlap;
    pr.b_from_a_prior = normalize_homography(w.search[c.b].inverse() * w.search[c.a]);
    pr.b_from_a = pr.b_from_a_prior;
    // Drift compensation: a pair whose corrected prior was verified last frame searches a small
    // radius and needs no coarse vote.
    MatchOptions mo = o.match;
    if (w.filter != nullptr) {
      if (const auto radius = w.filter->verified_radius(c.a, c.b)) {
        mo.radius_px = *radius;
        mo.coarse_pass = false;
      }
    }
    pr.search_radius_px = mo.radius_px;
    pr.coarse_pass = mo.coarse_pass && o.matcher == MatcherKind::kSearchRegion;
    const FeatureSet& fa = w.features[c.a];
    const FeatureSet& fb = w.features[c.b];
    if (fa.size() == 0 || fb.size() == 0) return;
    const MatchReport m = o.matcher == MatcherKind::kSearchRegion
                              ? match_search_region(fa, grids[c.b], pr.b_from_a_prior, mo)
                              : match_brute_force(fa, fb, mo);
    pr.matches = static_cast<int>(m.matches.size());
    pr.comparisons = m.comparisons;
    Work::Matches& out = w.matches[k];
    for (const FeatureMatch& fm : m.matches) {
      out.src.emplace_back(fa.keypoints[fm.a].x, fa.keypoints[fm.a].y);
      out.dst.emplace_back(fb.keypoints[fm.b].x, fb.keypoints[fm.b].y);
      out.src_keypoint.push_back(fm.a);
    }
  });
  for (const PairResult& pr : w.out.pairs) {
    w.out.steps.comparisons += pr.comparisons;
    w.out.steps.coarse_passes += pr.coarse_pass;
  }
}

void GroundStation::estimate_pairs(Work& w) const {
  const GroundStationOptions& o = options_;
  w.refine_now = o.subpixel.enabled && w.set.index % o.subpixel.every_k_frames == 0;
  std::vector<HomographyEstimator> problems;
  std::vector<size_t> which;
  for (size_t k = 0; k < w.candidates.size(); ++k) {
    if (w.matches[k].src.size() < 4) continue;
    // One refit with one Gauss-Newton step after the DLT when the sub-pixel stage re-solves the
    // pairs from re-measured points anyway (docs/STITCHING.md, section 13, for what it cost).
    problems.emplace_back(&w.matches[k].src, &w.matches[k].dst, w.refine_now ? 1 : 3);
    which.push_back(k);
  }
  RansacOptions ro = o.ransac;
  ro.random_seed = ransac_detail::mix(o.ransac.random_seed, static_cast<uint64_t>(w.set.index));
  if (w.refine_now) ro.refit_rounds = std::min(ro.refit_rounds, 1);  // the sub-pixel stage re-solves
  auto reports = ransac_batch(problems, ro, pool_);
  w.ransac.assign(w.candidates.size(), {});
  for (size_t q = 0; q < which.size(); ++q) w.ransac[which[q]] = std::move(reports[q]);
  w.out.steps.ransac_problems = static_cast<int>(problems.size());
  // The support checks: enough matches for RANSAC to run, a model, enough inliers.
  for (size_t k = 0; k < w.candidates.size(); ++k) {
    PairResult& pr = w.out.pairs[k];
    const auto& rr = w.ransac[k];
    pr.inliers = rr.inliers;
    pr.rejection = check_support(pr.matches, rr.success, rr.inliers, o.checks);
    if (!rr.success) continue;
    pr.rms_px = rr.rms_px;
    pr.b_from_a = rr.model;
  }
}

void GroundStation::refine_pairs(Work& w) const {
  if (!w.refine_now) return;
  parallel_for(pool_, w.candidates.size(), [&](size_t k) {
    PairResult& pr = w.out.pairs[k];
    if (pr.rejection != PairRejection::kNone) return;
    const auto& rr = w.ransac[k];
    const Work::Matches& m = w.matches[k];
    // Points to re-measure: the inlier keypoints of a, finest pyramid levels first.
    std::vector<std::pair<std::pair<int, float>, Eigen::Vector2d>> order;
    const FeatureSet& fa = w.features[pr.a];
    for (size_t q = 0; q < m.src.size(); ++q) {
      if (!rr.inlier_mask[q]) continue;
      const Keypoint& kp = fa.keypoints[m.src_keypoint[q]];
      order.push_back({{kp.octave, -kp.response}, m.src[q]});
    }
    std::sort(order.begin(), order.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
    std::vector<Eigen::Vector2d> pts;
    for (const auto& e : order) pts.push_back(e.second);
    const SubpixelReport sr = refine_subpixel(w.gray[pr.a], w.gray[pr.b], rr.model, pts, options_.subpixel);
    if (sr.success) {
      pr.b_from_a = sr.cam_j_from_cam_i;
      pr.refined = true;
      pr.refined_points = sr.used;
      pr.rms_px = sr.median_residual_px;
    } else {
      pr.refine_note = sr.reason;
    }
  });
  for (const PairResult& pr : w.out.pairs) w.out.steps.refined += pr.refined;
}

void GroundStation::check_pairs(Work& w) const {
  for (PairResult& pr : w.out.pairs) {
    if (pr.rejection != PairRejection::kNone) continue;
    const Eigen::Matrix3d& ka = sources_[pr.a].calibration.intrinsics.camera_matrix;
    const Eigen::Matrix3d& kb = sources_[pr.b].calibration.intrinsics.camera_matrix;
    pr.rejection = check_tilt(pr.b_from_a, ka, w.enu_from_cam[pr.a], kb, w.enu_from_cam[pr.b], options_.checks,
                              &pr.tilt_deg);
    if (pr.rejection != PairRejection::kNone) continue;
    pr.accepted = true;
    ++w.out.steps.accepted;
    const FramePacket& pa = *w.set.packets[pr.a];
    const FramePacket& pb = *w.set.packets[pr.b];
    PairConstraint c = constraint_of(pr, pa, pb, std::min(1.0, pr.inliers / 100.0), false);
    for (const Eigen::Vector2d& x : c.points_a)
      pr.prior_residual_px = std::max(pr.prior_residual_px,
                                      (apply_homography(pr.b_from_a_prior, x) - apply_homography(pr.b_from_a, x)).norm());
    if (c.points_a.size() >= 3) w.constraints.push_back(std::move(c));
  }
}

// Failure recovery (eq. 10): a dropped pair whose last good homography and both flows chain up to
// this frame set is predicted, and the prediction must pass the same tilt check.
void GroundStation::recover_pairs(Work& w) const {
  if (!w.fused()) return;
  for (PairResult& pr : w.out.pairs) {
    if (pr.accepted) continue;
    const FramePacket& pa = *w.set.packets[pr.a];
    const FramePacket& pb = *w.set.packets[pr.b];
    const auto h = w.filter->recover_pair(pr.a, pr.b, pa.flow, pb.flow, options_.checks.min_inliers);
    if (!h) continue;
    const Eigen::Matrix3d& ka = sources_[pr.a].calibration.intrinsics.camera_matrix;
    const Eigen::Matrix3d& kb = sources_[pr.b].calibration.intrinsics.camera_matrix;
    double tilt = 0;
    if (check_tilt(*h, ka, w.enu_from_cam[pr.a], kb, w.enu_from_cam[pr.b], options_.checks, &tilt) !=
        PairRejection::kNone)
      continue;
    pr.predicted = true;
    pr.tilt_deg = tilt;
    pr.b_from_a = *h;
    ++w.out.steps.recovered;
    PairConstraint c = constraint_of(pr, pa, pb, w.filter->options().predicted_pair_weight, true);
    if (c.points_a.size() >= 3) w.constraints.push_back(std::move(c));
  }
}

}  // namespace skystitch
