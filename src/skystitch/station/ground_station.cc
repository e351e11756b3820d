#include "skystitch/station/ground_station.h"

#include <cmath>
#include <stdexcept>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "skystitch/compose/exposure.h"
#include "skystitch/compose/ground_crop.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/orthorectify.h"
#include "skystitch/station/estimate_work.h"
#include "skystitch/util/timer.h"

namespace skystitch {

OptionProblems GroundStationOptions::check() const {
  return OptionProblems()
      .above_at_most("min_pair_overlap", min_pair_overlap, 0.0, 1.0)
      .at_least("max_pairs_per_source", max_pairs_per_source, 0)
      .at_least("brute_retries", brute_retries, 0)
      .nested("match", match.check())
      .nested("ransac", ransac.check())
      .nested("subpixel", subpixel.check())
      .nested("checks", checks.check())
      .nested("align", align.check())
      .above("prior_sigma_m", prior_sigma_m, 0.0)
      .nested("consistency", consistency.check())
      .nested("compose", compose.check())
      .nested("temporal", temporal.check());
}

GroundStation::GroundStation(std::vector<SourceSetup> sources, const Geodetic& reference, const Canvas& canvas,
                             GroundStationOptions options, ThreadPool* pool)
    : sources_(std::move(sources)), enu_(reference), canvas_(canvas), options_(std::move(options)), pool_(pool) {
  options_.check().throw_if_invalid("GroundStation");
  if (!canvas_.check()) throw std::invalid_argument("GroundStation: empty canvas");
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

TemporalFilter GroundStation::make_filter() const { return TemporalFilter(options_.temporal, options_.match.radius_px); }

FrameAlignment GroundStation::estimate(const FrameSet& set, TemporalFilter* filter) const {
  if (set.packets.size() != sources_.size()) throw std::invalid_argument("GroundStation: frame set size");
  if (options_.temporal.mode == TemporalMode::kStitching) filter = nullptr;
  Work w(set, filter);
  w.out.t_us = set.t_us;
  w.out.sources.resize(w.n);
  auto& tm = w.out.timings_ms;
  for (const char* k : {"features", "priors", "match", "ransac", "subpixel", "align"}) tm[k] = 0.0;
  auto timed = [&](const char* stage, auto&& step) {
    ScopedTimer t(&tm[stage]);
    step();
  };
  timed("features", [&] { unpack_features(w); });
  timed("priors", [&] { compute_priors(w); });
  select_pairs(w);
  timed("match", [&] { match_pairs(w); });
  timed("ransac", [&] { estimate_pairs(w); });
  timed("subpixel", [&] { refine_pairs(w); });
  check_pairs(w);
  check_telemetry(w);
  recover_pairs(w);
  timed("align", [&] { align(w); });
  if (w.filter != nullptr) timed("temporal", [&] { advance_temporal(w); });
  return std::move(w.out);
}

void GroundStation::unpack_features(Work& w) const {
  w.features.assign(w.n, FeatureSet{});
  w.gray.assign(w.n, cv::Mat());
  std::vector<char> unreadable(w.n, 0);
  parallel_for(pool_, w.n, [&](size_t s) {
    const FramePacket* p = w.set.packets[s];
    if (p == nullptr) return;
    auto f = deserialize_features(p->features);
    if (f.ok()) {
      w.features[s] = std::move(*f);
    } else {
      unreadable[s] = !p->features.empty();
    }
    if (options_.subpixel.enabled) cv::cvtColor(p->image, w.gray[s], cv::COLOR_BGR2GRAY);
  });
  for (int s = 0; s < w.n; ++s) {
    w.out.steps.sources += w.set.packets[s] != nullptr;
    w.out.steps.unreadable_features += unreadable[s];
  }
}

void GroundStation::compute_priors(Work& w) const {
  w.enu_from_cam.assign(w.n, Eigen::Matrix3d::Identity());
  w.prediction.assign(w.n, std::nullopt);
  w.search.assign(w.n, Eigen::Matrix3d::Identity());
  w.search_valid.assign(w.n, 0);
  for (int s = 0; s < w.n; ++s) {
    SourceResult& r = w.out.sources[s];
    const FramePacket* p = w.set.packets[s];
    if (p == nullptr) continue;
    r.frame = p->frame;
    r.features = static_cast<int>(w.features[s].size());
    r.telemetry_held = p->telemetry_held;
    r.features_at_ground = p->features_at_ground;
    r.flow = p->flow;
    r.prior_valid = prior(s, p->telemetry, &r.prior_pano_from_cam, &w.enu_from_cam[s]);
    const double h_acc = p->telemetry.h_acc_m;
    r.prior_sigma_px = (std::isfinite(h_acc) && h_acc > 0 ? h_acc : options_.prior_sigma_m) / canvas_.gsd_m;
    w.search[s] = r.prior_pano_from_cam;
    w.search_valid[s] = r.prior_valid;
    w.out.steps.priors += r.prior_valid;
    if (w.filter == nullptr) continue;
    w.prediction[s] = w.filter->predict(s, p->flow);
    w.out.steps.predictions += w.prediction[s].has_value();
    // A source aligned in the last frame set searches where its flow moved that alignment: free of
    // this frame's telemetry noise, so the pair radii shrink whatever that noise (a barometer's 0.3 m
    // jitter moves a telemetry prior by pixels every frame).
    if (w.prediction[s] && w.filter->options().drift_compensation && p->flow.inliers >= options_.checks.min_inliers) {
      w.search[s] = *w.prediction[s];
      w.search_valid[s] = 1;
      ++w.out.steps.flow_priors;
    } else if (r.prior_valid) {
      if (const auto corrected = w.filter->corrected_prior(s, r.prior_pano_from_cam)) {
        w.search[s] = *corrected;  // drift compensation
        ++w.out.steps.corrected_priors;
      }
    } else if (w.prediction[s]) {
      w.search[s] = *w.prediction[s];  // no usable telemetry: search where the flow says
      w.search_valid[s] = 1;
    }
  }
}

FrameAlignment GroundStation::priors_only(const FrameSet& set) const {
  FrameAlignment out;
  out.t_us = set.t_us;
  out.sources.resize(sources_.size());
  for (size_t s = 0; s < sources_.size() && s < set.packets.size(); ++s) {
    const FramePacket* p = set.packets[s];
    if (p == nullptr) continue;
    SourceResult& r = out.sources[s];
    r.frame = p->frame;
    r.telemetry_held = p->telemetry_held;
    r.flow = p->flow;
    r.prior_valid = prior(static_cast<int>(s), p->telemetry, &r.prior_pano_from_cam, nullptr);
    r.state = r.prior_valid ? SourceState::kPrior : SourceState::kMissing;
    r.pano_from_cam = r.prior_pano_from_cam;
  }
  return out;
}

cv::Mat GroundStation::compose(const FrameSet& set, FrameAlignment* a, const ExposureModel* exposure) const {
  if (set.packets.size() != sources_.size() || a->sources.size() != sources_.size())
    throw std::invalid_argument("GroundStation::compose: frame set or alignment size");
  if (exposure != nullptr && exposure->size() != sources_.size())
    throw std::invalid_argument("GroundStation::compose: the exposure model must hold one entry per source");
  std::vector<ComposeSource> inputs;
  std::vector<cv::Vec3d> gains;  // of a kept exposure model, for the sources composed
  std::vector<cv::Mat> cropped;  // views of oblique frames cut to their near ground (ground_crop.h)
  cropped.reserve(sources_.size());
  for (size_t s = 0; s < sources_.size(); ++s) {
    const SourceState st = a->sources[s].state;
    if (st == SourceState::kMissing) continue;
    const FramePacket* p = set.packets[s];
    if (p == nullptr && st == SourceState::kExtrapolated && s < set.held.size()) p = set.held[s];
    if (p == nullptr) continue;
    const Eigen::Matrix3d& h = a->sources[s].pano_from_cam;
    const GroundCrop crop = ground_crop(h, p->image.cols, p->image.rows, options_.compose.max_stretch);
    if (crop.empty) continue;
    if (crop.cut) {
      cropped.push_back(p->image(crop.rect));
      Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
      shift(0, 2) = crop.rect.x, shift(1, 2) = crop.rect.y;
      inputs.push_back({&cropped.back(), normalize_homography(h * shift)});
    } else {
      inputs.push_back({&p->image, h});
    }
    if (exposure != nullptr) gains.push_back(exposure->gains()[s]);
  }
  cv::Mat pano;
  if (inputs.empty()) {
    pano = cv::Mat::zeros(canvas_.height, canvas_.width, CV_8UC3);
    a->timings_ms["compose"] = 0.0;
    return pano;
  }
  Stopwatch watch;
  const ExposureModel kept(std::move(gains));
  const ComposeReport r =
      compose_panorama(canvas_, inputs, options_.compose, pool_, &pano, exposure != nullptr ? &kept : nullptr);
  a->timings_ms["compose"] = watch.elapsed_ms();
  a->timings_ms["compose_warp"] = r.warp_ms;
  a->timings_ms["compose_gain"] = r.gain_ms;
  a->timings_ms["compose_seam"] = r.seam_ms;
  a->timings_ms["compose_blend"] = r.blend_ms;
  return pano;
}

}  // namespace skystitch
