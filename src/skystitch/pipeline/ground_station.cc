#include "skystitch/pipeline/ground_station.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "skystitch/align/overlap_graph.h"
#include "skystitch/estimate/homography_estimator.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/orthorectify.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/geometry/rotation.h"
#include "skystitch/util/timer.h"

namespace skystitch {

bool GroundStationOptions::check() const {
  return min_pair_overlap > 0 && min_pair_overlap <= 1 && max_pairs_per_source >= 0 && match.check() &&
         ransac.check() && subpixel.check() && checks.check() && align.check() && prior_sigma_m > 0 && compose.check() &&
         temporal.check();
}

GroundStation::GroundStation(std::vector<SourceSetup> sources, const Geodetic& reference, const Canvas& canvas,
                             GroundStationOptions options, ThreadPool* pool)
    : sources_(std::move(sources)), enu_(reference), canvas_(canvas), options_(std::move(options)), pool_(pool) {
  if (!options_.check()) throw std::invalid_argument("GroundStation: invalid options");
  if (!canvas_.check()) throw std::invalid_argument("GroundStation: empty canvas");
}

bool telemetry_pose(const LocalEnu& enu, const CameraCalibration& calibration, const TelemetrySample& t,
                    CameraPose* pose) {
  if (!t.is_finite() || !(t.alt_agl_m > 0.1)) return false;
  const Eigen::Vector3d e = enu.enu_from_geodetic({t.lat_deg, t.lon_deg, enu.reference().alt_m + t.alt_agl_m});
  pose->position = Eigen::Vector3d(e.x(), e.y(), t.alt_agl_m);
  pose->enu_from_cam = enu_from_camera(t.attitude, calibration.body_from_camera);
  return pose->position.allFinite() && pose->enu_from_cam.allFinite();
}

bool GroundStation::prior(int s, const TelemetrySample& t, Eigen::Matrix3d* pano_from_cam,
                          Eigen::Matrix3d* enu_from_cam) const {
  CameraPose pose;
  if (!telemetry_pose(enu_, sources_[s].calibration, t, &pose)) return false;
  const Eigen::Matrix3d g = ground_from_cam(sources_[s].calibration.intrinsics.camera_matrix, pose);
  if (!g.allFinite()) return false;
  *pano_from_cam = normalize_homography(canvas_.pano_from_ground() * g);
  if (enu_from_cam != nullptr) *enu_from_cam = pose.enu_from_cam;
  return pano_from_cam->allFinite();
}

namespace {

void copy_flow(const FramePacket& p, SourceResult* r) {
  r->flow_from_frame = p.flow_from_frame;
  r->flow_valid = p.flow_valid;
  r->flow_inliers = p.flow_inliers;
  r->flow_now_from_prev = p.flow_now_from_prev;
}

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

}  // namespace

FrameAlignment GroundStation::estimate(const FrameSet& set, TemporalState* state) const {
  const GroundStationOptions& o = options_;
  const int n = static_cast<int>(sources_.size());
  if (static_cast<int>(set.packets.size()) != n) throw std::invalid_argument("GroundStation: frame set size");
  FrameAlignment out;
  out.t_us = set.t_us;
  out.sources.resize(n);
  std::vector<FeatureSet> features(n);
  std::vector<cv::Mat> gray(n);
  std::vector<Eigen::Matrix3d> enu_from_cam(n, Eigen::Matrix3d::Identity());
  auto& tm = out.timings_ms;
  for (const char* k : {"features", "priors", "match", "ransac", "subpixel", "align"}) tm[k] = 0.0;

  {
    ScopedTimer t(&tm["features"]);
    parallel_for(pool_, n, [&](size_t s) {
      const FramePacket* p = set.packets[s];
      if (p == nullptr) return;
      auto f = deserialize_features(p->features);
      if (f.ok()) features[s] = std::move(*f);
      if (o.subpixel.enabled) cv::cvtColor(p->image, gray[s], cv::COLOR_BGR2GRAY);
    });
  }
  const TemporalOptions& to = o.temporal;
  if (state != nullptr && state->sources.size() != static_cast<size_t>(n)) state->sources.assign(n, TemporalSource{});
  const bool fused = state != nullptr && to.mode == TemporalMode::kFused;
  std::vector<SourceFootprint> footprints(n);
  // Per source: its previous alignment advanced by the flow that came with this frame, when the
  // flow starts at the frame the state is at.
  std::vector<char> have_prediction(n, 0);
  std::vector<Eigen::Matrix3d> prediction(n, Eigen::Matrix3d::Identity());
  // The priors the matcher searches around: telemetry, corrected by the last stitched offset.
  std::vector<Eigen::Matrix3d> search(n, Eigen::Matrix3d::Identity());
  {
    ScopedTimer t(&tm["priors"]);
    for (int s = 0; s < n; ++s) {
      SourceResult& r = out.sources[s];
      const FramePacket* p = set.packets[s];
      if (p == nullptr) continue;
      r.frame = p->frame;
      r.features = static_cast<int>(features[s].size());
      r.telemetry_held = p->telemetry_held;
      copy_flow(*p, &r);
      r.prior_valid = prior(s, p->telemetry, &r.prior_pano_from_cam, &enu_from_cam[s]);
      search[s] = r.prior_pano_from_cam;
      bool search_valid = r.prior_valid;
      if (state != nullptr) {
        const TemporalSource& ts = state->sources[s];
        if (ts.valid && p->flow_valid && p->flow_from_frame == ts.frame) {
          prediction[s] = normalize_homography(ts.pano_from_cam * p->flow_now_from_prev.inverse());
          have_prediction[s] = prediction[s].allFinite();
        }
        if (to.drift_compensation && ts.correction_valid && r.prior_valid) {
          search[s] = normalize_homography(ts.correction * r.prior_pano_from_cam);
        } else if (!r.prior_valid && have_prediction[s]) {
          search[s] = prediction[s];  // no usable telemetry: search where the flow says
          search_valid = true;
        }
      }
      footprints[s] = {search_valid, search[s], p->image.cols, p->image.rows};
    }
  }
  const std::vector<CandidatePair> candidates = strongest_pairs(
      candidate_pairs(footprints, o.min_pair_overlap, o.prior_sigma_m / canvas_.gsd_m), o.max_pairs_per_source);
  out.pairs.resize(candidates.size());
  std::vector<std::vector<Eigen::Vector2d>> src(candidates.size()), dst(candidates.size());
  std::vector<std::vector<int>> src_keypoint(candidates.size());
  {
    ScopedTimer t(&tm["match"]);
    std::vector<FeatureGrid> grids(n);
    parallel_for(pool_, n, [&](size_t s) {
      if (features[s].size() > 0) grids[s] = FeatureGrid(features[s], o.match.grid_cols, o.match.grid_rows);
    });
    parallel_for(pool_, candidates.size(), [&](size_t k) {
      const CandidatePair& c = candidates[k];
      PairResult& pr = out.pairs[k];
      pr.a = c.a;
      pr.b = c.b;
      pr.predicted_overlap = c.overlap;
      pr.b_from_a_prior = normalize_homography(search[c.b].inverse() * search[c.a]);
      pr.b_from_a = pr.b_from_a_prior;
      // Drift compensation: a pair whose corrected prior was verified last frame searches a small
      // radius and needs no coarse vote.
      MatchOptions mo = o.match;
      if (state != nullptr && to.drift_compensation) {
        const auto it = state->pairs.find({c.a, c.b});
        if (it != state->pairs.end() && it->second.radius_px > 0 && it->second.radius_px < mo.radius_px) {
          mo.radius_px = it->second.radius_px;
          mo.coarse_pass = false;
        }
      }
      pr.search_radius_px = mo.radius_px;
      pr.coarse_pass = mo.coarse_pass && o.matcher == MatcherKind::kSearchRegion;
      if (features[c.a].size() == 0 || features[c.b].size() == 0) return;
      const MatchReport m = o.matcher == MatcherKind::kSearchRegion
                                ? match_search_region(features[c.a], grids[c.b], pr.b_from_a_prior, mo)
                                : match_brute_force(features[c.a], features[c.b], mo);
      pr.matches = static_cast<int>(m.matches.size());
      pr.comparisons = m.comparisons;
      for (const FeatureMatch& fm : m.matches) {
        const Keypoint& ka = features[c.a].keypoints[fm.a];
        const Keypoint& kb = features[c.b].keypoints[fm.b];
        src[k].emplace_back(ka.x, ka.y);
        dst[k].emplace_back(kb.x, kb.y);
        src_keypoint[k].push_back(fm.a);
      }
    });
  }
  std::vector<RansacReport<Eigen::Matrix3d>> ransac(candidates.size());
  const bool refine_now = o.subpixel.enabled && set.index % o.subpixel.every_k_frames == 0;
  {
    ScopedTimer t(&tm["ransac"]);
    std::vector<HomographyEstimator> problems;
    std::vector<size_t> which;
    for (size_t k = 0; k < candidates.size(); ++k) {
      if (src[k].size() < 4) continue;
      // One refit with one Gauss-Newton step after the DLT when the sub-pixel stage re-solves the
      // pairs from re-measured points anyway (docs/STITCHING.md, section 13, for what it cost).
      problems.emplace_back(&src[k], &dst[k], refine_now ? 1 : 3);
      which.push_back(k);
    }
    RansacOptions ro = o.ransac;
    ro.random_seed = ransac_detail::mix(o.ransac.random_seed, static_cast<uint64_t>(set.index));
    if (refine_now) ro.refit_rounds = std::min(ro.refit_rounds, 1);  // the sub-pixel stage re-solves
    auto reports = ransac_batch(problems, ro, pool_);
    for (size_t q = 0; q < which.size(); ++q) ransac[which[q]] = std::move(reports[q]);
  }
  {
    ScopedTimer t(&tm["subpixel"]);
    parallel_for(pool_, candidates.size(), [&](size_t k) {
      PairResult& pr = out.pairs[k];
      const auto& rr = ransac[k];
      pr.inliers = rr.inliers;
      if (!rr.success) {
        pr.reason = pr.matches < 4 ? "few_matches" : "ransac_failed";
        return;
      }
      pr.inliers = rr.inliers;
      pr.rms_px = rr.rms_px;
      pr.b_from_a = rr.model;
      if (rr.inliers < o.checks.min_inliers) {
        pr.reason = "few_inliers";
        return;
      }
      if (!refine_now) return;
      // Points to re-measure: the inlier keypoints of a, finest pyramid levels first.
      std::vector<std::pair<std::pair<int, float>, Eigen::Vector2d>> order;
      const FeatureSet& fa = features[pr.a];
      for (size_t q = 0; q < src[k].size(); ++q) {
        if (!rr.inlier_mask[q]) continue;
        const Keypoint& kp = fa.keypoints[src_keypoint[k][q]];
        order.push_back({{kp.octave, -kp.response}, src[k][q]});
      }
      std::sort(order.begin(), order.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
      std::vector<Eigen::Vector2d> pts;
      for (const auto& e : order) pts.push_back(e.second);
      const SubpixelReport sr = refine_subpixel(gray[pr.a], gray[pr.b], rr.model, pts, o.subpixel);
      if (sr.success) {
        pr.b_from_a = sr.cam_j_from_cam_i;
        pr.refined = true;
        pr.refined_points = sr.used;
        pr.rms_px = sr.median_residual_px;
      } else {
        pr.refine_note = sr.reason;
      }
    });
  }
  // Checks: inliers, then the plane tilt after orthorectification.
  std::vector<PairConstraint> constraints;
  for (PairResult& pr : out.pairs) {
    if (!pr.reason.empty()) continue;
    const Eigen::Matrix3d& ka = sources_[pr.a].calibration.intrinsics.camera_matrix;
    const Eigen::Matrix3d& kb = sources_[pr.b].calibration.intrinsics.camera_matrix;
    pr.tilt_deg = orthorectified_tilt_deg(pr.b_from_a, ka, enu_from_cam[pr.a], kb, enu_from_cam[pr.b]);
    if (pr.tilt_deg > o.checks.max_tilt_deg) {
      pr.reason = "tilt";
      continue;
    }
    pr.accepted = true;
    pr.reason = "ok";
    const FramePacket* pa = set.packets[pr.a];
    const FramePacket* pb = set.packets[pr.b];
    PairConstraint c;
    c.a = pr.a;
    c.b = pr.b;
    c.b_from_a = pr.b_from_a;
    c.points_a = overlap_samples(pr.b_from_a, pa->image.cols, pa->image.rows, pb->image.cols, pb->image.rows);
    c.weight = std::min(1.0, pr.inliers / 100.0);
    for (const Eigen::Vector2d& x : c.points_a)
      pr.prior_residual_px = std::max(pr.prior_residual_px,
                                      (apply_homography(pr.b_from_a_prior, x) - apply_homography(pr.b_from_a, x)).norm());
    if (c.points_a.size() >= 3) constraints.push_back(std::move(c));
  }
  // Failure recovery (eq. 10): a dropped pair whose last good homography and both flows chain up to
  // this frame set is predicted, and the prediction must pass the same checks.
  if (fused && to.recover_pairs) {
    for (PairResult& pr : out.pairs) {
      if (pr.accepted) continue;
      const auto it = state->pairs.find({pr.a, pr.b});
      if (it == state->pairs.end() || !it->second.valid || it->second.predicted_frames >= to.max_predicted_frames) continue;
      const FramePacket* pa = set.packets[pr.a];
      const FramePacket* pb = set.packets[pr.b];
      if (!pa->flow_valid || !pb->flow_valid || pa->flow_from_frame != it->second.frame_a ||
          pb->flow_from_frame != it->second.frame_b)
        continue;
      if (std::min(pa->flow_inliers, pb->flow_inliers) < o.checks.min_inliers) continue;
      const Eigen::Matrix3d h = predict_pair(it->second.b_from_a, pa->flow_now_from_prev, pb->flow_now_from_prev);
      if (!h.allFinite()) continue;
      const Eigen::Matrix3d& ka = sources_[pr.a].calibration.intrinsics.camera_matrix;
      const Eigen::Matrix3d& kb = sources_[pr.b].calibration.intrinsics.camera_matrix;
      const double tilt = orthorectified_tilt_deg(h, ka, enu_from_cam[pr.a], kb, enu_from_cam[pr.b]);
      if (!(tilt <= o.checks.max_tilt_deg)) continue;
      pr.predicted = true;
      pr.tilt_deg = tilt;
      pr.b_from_a = h;
      PairConstraint c;
      c.a = pr.a;
      c.b = pr.b;
      c.b_from_a = h;
      c.points_a = overlap_samples(h, pa->image.cols, pa->image.rows, pb->image.cols, pb->image.rows);
      c.weight = to.predicted_pair_weight;
      c.predicted = true;
      if (c.points_a.size() >= 3) constraints.push_back(std::move(c));
    }
  }
  {
    ScopedTimer t(&tm["align"]);
    std::vector<SourcePrior> priors(n);
    for (int s = 0; s < n; ++s) {
      const FramePacket* p = set.packets[s];
      if (p == nullptr) continue;
      priors[s] = {out.sources[s].prior_valid, out.sources[s].prior_pano_from_cam, p->image.cols, p->image.rows};
      if (fused && to.fusion == FusionMethod::kJointFilter && have_prediction[s]) {
        priors[s].temporal_valid = true;
        priors[s].temporal_pano_from_cam = prediction[s];
      }
    }
    AlignOptions ao = o.align;
    ao.prior_sigma_px = o.prior_sigma_m / canvas_.gsd_m;
    const AlignReport ar = align_sources(priors, constraints, ao);
    for (int s = 0; s < n; ++s) {
      out.sources[s].state = ar.state[s];
      out.sources[s].pano_from_cam = ar.pano_from_cam[s];
    }
    out.loops_closed = ar.loops_closed;
    out.align_rms_px = ar.pair_rms_px;
  }
  if (state == nullptr) return out;
  {
    ScopedTimer t(&tm["temporal"]);
    if (to.mode == TemporalMode::kFlow) {
      // Flow only: a source placed once keeps following its flow; stitching only (re)starts it.
      for (int s = 0; s < n; ++s) {
        if (!have_prediction[s]) continue;
        out.sources[s].pano_from_cam = prediction[s];
        out.sources[s].state = SourceState::kPredicted;
      }
    } else if (fused && to.fusion == FusionMethod::kMekf) {
      fuse_mekf(set, constraints, have_prediction, prediction, state, &out);
    }
    // A source with neither a pair nor a flow (a textureless frame) is still placed by telemetry, but
    // by its drift-compensated prior, which the last stitched frame verified: a few pixels off
    // instead of the raw GPS error.
    if (to.drift_compensation) {
      for (int s = 0; s < n; ++s) {
        SourceResult& r = out.sources[s];
        if (r.state == SourceState::kPrior && r.prior_valid && state->sources[s].correction_valid) r.pano_from_cam = search[s];
      }
    }
    // Late or missing frames: the last frame advanced by its flow. Warping that frame by the flow F
    // and placing it at the advanced pose X F^-1 puts its ground content exactly where X puts the
    // unwarped frame (the flow cancels), so the last frame is composited at its own alignment and the
    // advanced pose is recorded for tools that want where the camera is now.
    for (int s = 0; s < n; ++s) {
      const TemporalSource& ts = state->sources[s];
      if (set.packets[s] != nullptr || to.late != LatePolicy::kExtrapolate || !ts.valid ||
          ts.extrapolated >= to.max_extrapolated_frames || set.held.size() != static_cast<size_t>(n) ||
          set.held[s] == nullptr || set.held[s]->frame != ts.frame)
        continue;
      const FramePacket& last = *set.held[s];  // the frame the state is at, with the flow it came with
      Eigen::Matrix3d advanced = ts.pano_from_cam;
      const Eigen::Matrix3d step = last.flow_valid ? Eigen::Matrix3d(last.flow_now_from_prev.inverse())
                                                   : Eigen::Matrix3d::Identity();
      for (int k = 0; k <= ts.extrapolated; ++k) advanced = normalize_homography(advanced * step);
      SourceResult& r = out.sources[s];
      r.state = SourceState::kExtrapolated;
      r.pano_from_cam = ts.pano_from_cam;
      r.extrapolated_pano_from_cam = advanced;
      r.frame = ts.frame;
    }
    advance_state(set, out, state);
  }
  return out;
}

void GroundStation::fuse_mekf(const FrameSet& set, const std::vector<PairConstraint>& constraints,
                              const std::vector<char>& have_prediction, const std::vector<Eigen::Matrix3d>& prediction,
                              TemporalState* state, FrameAlignment* out) const {
  const TemporalOptions& to = options_.temporal;
  const int n = static_cast<int>(sources_.size());
  const Eigen::Matrix3d ground_from_pano = canvas_.ground_from_pano();
  const double deg = M_PI / 180.0;
  std::vector<Eigen::Matrix3d> k(n), rotation(n, Eigen::Matrix3d::Identity());
  std::vector<Eigen::Vector3d> centre(n, Eigen::Vector3d::Zero());
  std::vector<char> active(n, 0);
  std::vector<CameraPose> stitched(n);
  for (int s = 0; s < n; ++s) {
    k[s] = sources_[s].calibration.intrinsics.camera_matrix;
    auto pose_of = [&](const Eigen::Matrix3d& pano_from_cam, CameraPose* pose) {
      return pose_from_ground_homography(k[s], ground_from_pano * pano_from_cam, pose);
    };
    SourceResult& r = out->sources[s];
    if (set.packets[s] == nullptr || (r.state != SourceState::kStitched && r.state != SourceState::kPredicted)) continue;
    CameraPose measured;
    if (!pose_of(r.pano_from_cam, &measured)) continue;
    TemporalSource& ts = state->sources[s];
    CameraPose predicted, before;
    centre[s] = measured.position;
    if (ts.filter_valid && have_prediction[s] && pose_of(prediction[s], &predicted) && pose_of(ts.pano_from_cam, &before)) {
      // The flow turned the camera as it moved its placement: apply that turn to the filtered rotation.
      const Eigen::Matrix3d turn = predicted.enu_from_cam * before.enu_from_cam.transpose();
      const RotationFilterStep step = rotation_filter(turn * ts.rotation, ts.covariance, to.mekf_process_deg * deg,
                                                      measured.enu_from_cam, to.mekf_measurement_deg * deg);
      ts.rotation = step.rotation;
      ts.covariance = step.covariance;
    } else {
      ts.rotation = measured.enu_from_cam;
      ts.covariance = std::pow(to.mekf_measurement_deg * deg, 2) * Eigen::Matrix3d::Identity();
    }
    ts.filter_valid = true;
    rotation[s] = ts.rotation;
    stitched[s] = measured;
    active[s] = 1;
  }
  // Translations: least squares on the pairs' overlap points with the filtered rotations.
  std::vector<CentrePair> pairs;
  for (const PairConstraint& c : constraints) {
    CentrePair p{c.a, c.b, c.points_a, {}, c.weight};
    for (const Eigen::Vector2d& x : c.points_a) p.pixels_b.push_back(apply_homography(c.b_from_a, x));
    pairs.push_back(std::move(p));
  }
  const double pair_sigma_m = options_.align.pair_sigma_px * canvas_.gsd_m;
  if (!solve_centres(k, rotation, active, pairs, pair_sigma_m, to.mekf_centre_sigma_m, &centre)) return;
  // The filtered pose replaces the stitched one as a correction of the stitched placement, so that
  // what a rigid camera cannot express of the 8-parameter fit (the sub-pixel detail) is kept.
  for (int s = 0; s < n; ++s) {
    if (!active[s]) continue;
    const Eigen::Matrix3d filtered = ground_from_cam(k[s], CameraPose{centre[s], rotation[s]});
    const Eigen::Matrix3d rigid = ground_from_cam(k[s], stitched[s]);
    const Eigen::Matrix3d pano = normalize_homography(canvas_.pano_from_ground() * filtered * rigid.inverse() *
                                                      ground_from_pano * out->sources[s].pano_from_cam);
    if (pano.allFinite()) out->sources[s].pano_from_cam = pano;
  }
}

void GroundStation::advance_state(const FrameSet& set, const FrameAlignment& out, TemporalState* state) const {
  const int n = static_cast<int>(sources_.size());
  for (int s = 0; s < n; ++s) {
    TemporalSource& ts = state->sources[s];
    const SourceResult& r = out.sources[s];
    const FramePacket* p = set.packets[s];
    if (p == nullptr) {
      ++ts.extrapolated;
      continue;
    }
    const bool placed = r.state == SourceState::kStitched || r.state == SourceState::kPredicted;
    ts.valid = placed;
    ts.frame = p->frame;
    ts.extrapolated = 0;
    if (!placed) {
      ts.filter_valid = false;
      continue;
    }
    ts.pano_from_cam = r.pano_from_cam;
    if (r.prior_valid) {
      ts.correction = normalize_homography(r.pano_from_cam * r.prior_pano_from_cam.inverse());
      ts.correction_valid = ts.correction.allFinite();
    }
  }
  const double start = options_.match.radius_px;
  for (const PairResult& pr : out.pairs) {
    TemporalPair& tp = state->pairs[{pr.a, pr.b}];
    if (pr.accepted || pr.predicted) {
      tp.valid = true;
      tp.frame_a = set.packets[pr.a]->frame;
      tp.frame_b = set.packets[pr.b]->frame;
      tp.b_from_a = pr.b_from_a;
      tp.predicted_frames = pr.accepted ? 0 : tp.predicted_frames + 1;
    } else {
      tp = TemporalPair{};
    }
    tp.radius_px = pr.accepted ? next_search_radius(pr.prior_residual_px, start, options_.temporal) : 0.0;
  }
}


FrameAlignment GroundStation::priors_only(const FrameSet& set) const {
  FrameAlignment out;
  out.t_us = set.t_us;
  out.sources.resize(sources_.size());
  for (size_t s = 0; s < sources_.size(); ++s) {
    const FramePacket* p = set.packets[s];
    if (p == nullptr) continue;
    SourceResult& r = out.sources[s];
    r.frame = p->frame;
    r.telemetry_held = p->telemetry_held;
    copy_flow(*p, &r);
    r.prior_valid = prior(static_cast<int>(s), p->telemetry, &r.prior_pano_from_cam, nullptr);
    r.state = r.prior_valid ? SourceState::kPrior : SourceState::kMissing;
    r.pano_from_cam = r.prior_pano_from_cam;
  }
  return out;
}

cv::Mat GroundStation::compose(const FrameSet& set, FrameAlignment* a) const {
  std::vector<ComposeSource> inputs;
  for (size_t s = 0; s < sources_.size(); ++s) {
    const SourceState st = a->sources[s].state;
    if (st == SourceState::kMissing) continue;
    const FramePacket* p = set.packets[s];
    if (p == nullptr && st == SourceState::kExtrapolated && s < set.held.size()) p = set.held[s];
    if (p == nullptr) continue;
    inputs.push_back({&p->image, a->sources[s].pano_from_cam});
  }
  cv::Mat pano;
  if (inputs.empty()) {
    pano = cv::Mat::zeros(canvas_.height, canvas_.width, CV_8UC3);
    a->timings_ms["compose"] = 0.0;
    return pano;
  }
  Stopwatch watch;
  const ComposeReport r = compose_panorama(canvas_, inputs, options_.compose, pool_, &pano);
  a->timings_ms["compose"] = watch.elapsed_ms();
  a->timings_ms["compose_warp"] = r.warp_ms;
  a->timings_ms["compose_gain"] = r.gain_ms;
  a->timings_ms["compose_seam"] = r.seam_ms;
  a->timings_ms["compose_blend"] = r.blend_ms;
  return pano;
}

}  // namespace skystitch
