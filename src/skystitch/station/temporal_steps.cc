// GroundStation::estimate()'s last steps: global alignment, and the temporal stage around it
// (track/temporal_filter.h holds the state; these steps ask it and tell it the outcome).
#include <cmath>

#include <Eigen/Dense>

#include "skystitch/geometry/homography.h"
#include "skystitch/station/estimate_work.h"
#include "skystitch/util/statistics.h"

namespace skystitch {

void GroundStation::align(Work& w) const {
  std::vector<SourcePrior> priors(w.n);
  const bool joint_filter = w.fused() && options_.temporal.fusion == FusionMethod::kJointFilter;
  for (int s = 0; s < w.n; ++s) {
    const FramePacket* p = w.set.packets[s];
    if (p == nullptr) continue;
    const SourceResult& r = w.out.sources[s];
    // A flagged source's telemetry contradicts its pairs: it is placed from the images alone.
    priors[s] = {r.prior_valid && !r.telemetry.flagged, r.prior_pano_from_cam, p->image.cols, p->image.rows,
                 r.prior_sigma_px};
    if (r.telemetry.flagged) {
      priors[s].pano_from_cam = r.telemetry.placed_pano_from_cam;
      priors[s].start_only = true;
      // A flag for the rotation or the scale alone (a reversed compass): the GPS still places the centre.
      const double sigma = r.prior_sigma_px > 0 ? r.prior_sigma_px : options_.prior_sigma_m / canvas_.gsd_m;
      if (r.prior_valid && r.telemetry.position_px <= options_.consistency.max_sigmas * sigma) {
        priors[s].centre_valid = true;
        priors[s].centre = apply_homography(r.prior_pano_from_cam, {0.5 * (p->image.cols - 1), 0.5 * (p->image.rows - 1)});
      }
    }
    if (joint_filter && w.prediction[s]) {
      priors[s].temporal_valid = true;
      priors[s].temporal_pano_from_cam = *w.prediction[s];
    }
  }
  AlignOptions ao = options_.align;
  ao.prior_sigma_px = options_.prior_sigma_m / canvas_.gsd_m;
  const AlignReport ar = align_sources(priors, w.constraints, ao);
  for (int s = 0; s < w.n; ++s) {
    w.out.sources[s].state = ar.state[s];
    w.out.sources[s].pano_from_cam = ar.pano_from_cam[s];
  }
  w.out.loops_closed = ar.loops_closed;
  w.out.scale_held = ar.scale_held;
  w.out.align_rms_px = ar.pair_rms_px;
  // Each measured pair against the mosaic, pixels of b: its correspondences (a's point carried into
  // b by the final placements against where it was measured: the seams' misalignment at the matched
  // features), median; and its own homography against the placements over its constraint's points,
  // RMS (how far the mosaic bent the pair).
  std::vector<double> all_matches;
  for (size_t k = 0; k < w.out.pairs.size(); ++k) {
    PairResult& pr = w.out.pairs[k];
    if (!pr.accepted || ar.state[pr.a] == SourceState::kMissing || ar.state[pr.b] == SourceState::kMissing) continue;
    const Eigen::Matrix3d mosaic_b_from_a = normalize_homography(ar.pano_from_cam[pr.b].inverse() * ar.pano_from_cam[pr.a]);
    if (k < w.measured.size() && !w.measured[k].src.empty()) {
      const Work::Matches& m = w.measured[k];
      std::vector<double> r(m.src.size());
      for (size_t q = 0; q < r.size(); ++q) r[q] = (apply_homography(mosaic_b_from_a, m.src[q]) - m.dst[q]).norm();
      all_matches.insert(all_matches.end(), r.begin(), r.end());
      pr.match_residual_px = median(r);
    }
    for (const PairConstraint& c : w.constraints) {
      if (c.a != pr.a || c.b != pr.b || c.predicted || c.points_a.empty()) continue;
      double sum = 0;
      for (const Eigen::Vector2d& x : c.points_a)
        sum += (apply_homography(mosaic_b_from_a, x) - apply_homography(pr.b_from_a, x)).squaredNorm();
      pr.seam_residual_px = std::sqrt(sum / static_cast<double>(c.points_a.size()));
    }
  }
  w.out.match_points = static_cast<int>(all_matches.size());
  if (!all_matches.empty()) w.out.match_residual_px = median(std::move(all_matches));
}

void GroundStation::advance_temporal(Work& w) const {
  const TemporalOptions& to = w.filter->options();
  if (to.mode == TemporalMode::kFlow) {
    // Flow only: a source placed once keeps following its flow; stitching only (re)starts it.
    for (int s = 0; s < w.n; ++s) {
      if (!w.prediction[s]) continue;
      w.out.sources[s].pano_from_cam = *w.prediction[s];
      w.out.sources[s].state = SourceState::kPredicted;
      ++w.out.steps.flow_placed;
    }
  } else if (w.fused() && to.fusion == FusionMethod::kMekf) {
    fuse_mekf(w);
  }
  // A source with neither a pair nor a flow (a textureless frame) is still placed by telemetry, but
  // by its drift-compensated prior, which the last stitched frame verified: a few pixels off
  // instead of the raw GPS error.
  for (int s = 0; s < w.n; ++s) {
    SourceResult& r = w.out.sources[s];
    if (r.state != SourceState::kPrior || !r.prior_valid) continue;
    if (const auto corrected = w.filter->corrected_prior(s, r.prior_pano_from_cam)) {
      r.pano_from_cam = *corrected;
      ++w.out.steps.drift_placed;
    }
  }
  place_missing(w);
  std::vector<SourceOutcome> sources(w.n);
  for (int s = 0; s < w.n; ++s) {
    const FramePacket* p = w.set.packets[s];
    const SourceResult& r = w.out.sources[s];
    if (p == nullptr) continue;
    const bool placed = r.state == SourceState::kStitched || r.state == SourceState::kPredicted;
    sources[s] = {true, p->frame, placed, r.pano_from_cam, r.prior_valid, r.prior_pano_from_cam};
  }
  std::vector<PairOutcome> pairs;
  for (const PairResult& pr : w.out.pairs)
    pairs.push_back({pr.a, pr.b, pr.accepted, pr.predicted, w.set.packets[pr.a]->frame, w.set.packets[pr.b]->frame,
                     pr.b_from_a, pr.prior_residual_px});
  w.filter->advance(sources, pairs);
}

// The paper's fusion: the filter re-places every stitched source (MEKF on its rotation, least
// squares on the pairs for its centre).
void GroundStation::fuse_mekf(Work& w) const {
  std::vector<MekfSource> in(w.n);
  for (int s = 0; s < w.n; ++s) {
    const SourceResult& r = w.out.sources[s];
    const bool stitched = r.state == SourceState::kStitched || r.state == SourceState::kPredicted;
    in[s] = {sources_[s].calibration.intrinsics.camera_matrix, w.set.packets[s] != nullptr && stitched, r.pano_from_cam};
  }
  std::vector<CentrePair> pairs;
  for (const PairConstraint& c : w.constraints) {
    CentrePair p{c.a, c.b, c.points_a, {}, c.weight};
    for (const Eigen::Vector2d& x : c.points_a) p.pixels_b.push_back(apply_homography(c.b_from_a, x));
    pairs.push_back(std::move(p));
  }
  const PanoGround pano{canvas_.pano_from_ground(), canvas_.ground_from_pano(), canvas_.gsd_m};
  w.filter->fuse_mekf(pano, w.prediction, pairs, options_.align.pair_sigma_px * canvas_.gsd_m, &in);
  for (int s = 0; s < w.n; ++s) w.out.sources[s].pano_from_cam = in[s].pano_from_cam;
}

// Late or missing frames: the source's last frame, shown where the filter holds it (and recorded
// where its flow says the camera is now), while the late policy allows.
void GroundStation::place_missing(Work& w) const {
  if (w.set.held.size() != static_cast<size_t>(w.n)) return;
  for (int s = 0; s < w.n; ++s) {
    const FramePacket* last = w.set.held[s];
    if (w.set.packets[s] != nullptr || last == nullptr) continue;
    const auto e = w.filter->extrapolate(s, last->frame, last->flow);
    if (!e) continue;
    SourceResult& r = w.out.sources[s];
    r.state = SourceState::kExtrapolated;
    r.pano_from_cam = e->pano_from_cam;
    r.extrapolated_pano_from_cam = e->advanced_pano_from_cam;
    r.frame = e->frame;
    ++w.out.steps.extrapolated;
  }
}

}  // namespace skystitch
