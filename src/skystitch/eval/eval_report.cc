// The evaluation report's outputs: error statistics, JSON, the rotation CSV and plot, the table.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/eval/stitch_eval.h"

namespace skystitch {

nlohmann::json ErrorStats::to_json() const {
  return {{"count", count}, {"median_px", median}, {"p95_px", p95}, {"max_px", max}, {"mean_px", mean}};
}

ErrorStats error_stats(std::vector<double> v) {
  ErrorStats s;
  s.count = static_cast<int>(v.size());
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  auto q = [&](double f) {
    const double pos = f * (v.size() - 1);
    const size_t lo = static_cast<size_t>(std::floor(pos)), hi = std::min(v.size() - 1, lo + 1);
    return v[lo] + (pos - lo) * (v[hi] - v[lo]);
  };
  s.median = q(0.5);
  s.p95 = q(0.95);
  s.max = v.back();
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  return s;
}

nlohmann::json EvalReport::to_json() const {
  nlohmann::json bins = nlohmann::json::array();
  for (size_t k = 0; k < overlap_bin_pairs.size(); ++k) {
    bins.push_back({{"true_overlap_from", 0.2 * k},
                    {"true_overlap_to", 0.2 * (k + 1)},
                    {"pairs", overlap_bin_pairs[k]},
                    {"accepted", overlap_bin_accepted[k]},
                    {"mean_inliers", overlap_bin_mean_inliers[k]}});
  }
  return {{"frames", frames},
          {"frames_with_pairs", frames_with_pairs},
          {"accepted_pairs_error", accepted.to_json()},
          {"composited_pairs_error", composited.to_json()},
          {"prior_pairs_error", priors.to_json()},
          {"worst_composited_pair_per_frame", worst_composited.to_json()},
          {"worst_prior_pair_per_frame", worst_prior.to_json()},
          {"success_rate", success_rate},
          {"prior_success_rate", prior_success_rate},
          {"true_pairs", true_pairs},
          {"accepted_true_pairs", accepted_pairs},
          {"sources",
           {{"stitched", sources_stitched},
            {"predicted", sources_predicted},
            {"extrapolated", sources_extrapolated},
            {"prior", sources_prior},
            {"missing", sources_missing}}},
          {"inliers_by_true_overlap", bins},
          {"worst_accepted_pairs", worst_pairs},
          {"jitter_px", jitter_px},
          {"jitter_samples", jitter_samples},
          {"delivery_rate", delivery_rate},
          {"dropped_rate", dropped_rate}};
}

Status write_rotation_csv(const std::string& path, const std::vector<RotationSample>& rotations) {
  std::ofstream f(path, std::ios::trunc);
  if (!f) return Status::error(path + ": cannot write");
  f << "t_us,a,b,estimated_deg,true_deg\n";
  char buf[160];
  for (const RotationSample& r : rotations) {
    std::snprintf(buf, sizeof(buf), "%lld,%s,%s,%.6f,%.6f\n", static_cast<long long>(r.t_us), r.a.c_str(), r.b.c_str(),
                  r.estimated_deg, r.true_deg);
    f << buf;
  }
  return f ? Status() : Status::error(path + ": write failed");
}

Status write_rotation_plot(const std::string& path, const std::vector<RotationSample>& rotations) {
  // Up to four pairs, each its own panel: estimated (colour) and true (white) angle over time.
  std::vector<std::pair<std::string, std::string>> pairs;
  for (const RotationSample& r : rotations) {
    if (pairs.size() >= 4) break;
    if (std::find(pairs.begin(), pairs.end(), std::make_pair(r.a, r.b)) == pairs.end()) pairs.emplace_back(r.a, r.b);
  }
  const int panel_w = 800, panel_h = 200, margin = 40;
  cv::Mat img(std::max<int>(1, static_cast<int>(pairs.size())) * panel_h, panel_w, CV_8UC3, cv::Scalar(30, 30, 30));
  if (rotations.empty()) cv::putText(img, "no accepted pairs", {20, 100}, cv::FONT_HERSHEY_SIMPLEX, 0.8, {255, 255, 255});
  int64_t t0 = INT64_MAX, t1 = INT64_MIN;
  for (const RotationSample& r : rotations) t0 = std::min(t0, r.t_us), t1 = std::max(t1, r.t_us);
  const cv::Scalar colours[4] = {{80, 180, 255}, {120, 255, 120}, {255, 160, 80}, {200, 120, 255}};
  for (size_t q = 0; q < pairs.size(); ++q) {
    std::vector<const RotationSample*> mine;
    double lo = 1e300, hi = -1e300;
    for (const RotationSample& r : rotations) {
      if (r.a != pairs[q].first || r.b != pairs[q].second) continue;
      mine.push_back(&r);
      lo = std::min({lo, r.estimated_deg, r.true_deg});
      hi = std::max({hi, r.estimated_deg, r.true_deg});
    }
    if (hi - lo < 1e-3) lo -= 0.05, hi += 0.05;
    const int top = static_cast<int>(q) * panel_h;
    auto at = [&](int64_t t, double v) {
      const double x = t1 > t0 ? static_cast<double>(t - t0) / (t1 - t0) : 0.5;
      return cv::Point(margin + static_cast<int>(x * (panel_w - 2 * margin)),
                       top + panel_h - 25 - static_cast<int>((v - lo) / (hi - lo) * (panel_h - 50)));
    };
    for (size_t k = 1; k < mine.size(); ++k) {
      cv::line(img, at(mine[k - 1]->t_us, mine[k - 1]->true_deg), at(mine[k]->t_us, mine[k]->true_deg), {255, 255, 255},
               1, cv::LINE_AA);
      cv::line(img, at(mine[k - 1]->t_us, mine[k - 1]->estimated_deg), at(mine[k]->t_us, mine[k]->estimated_deg),
               colours[q], 2, cv::LINE_AA);
    }
    char label[160];
    std::snprintf(label, sizeof(label), "%s-%s rotation (deg): estimated (colour) vs true (white), %.3f .. %.3f",
                  pairs[q].first.c_str(), pairs[q].second.c_str(), lo, hi);
    cv::putText(img, label, {10, top + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {230, 230, 230}, 1, cv::LINE_AA);
  }
  if (!cv::imwrite(path, img)) return Status::error(path + ": cannot write PNG");
  return Status();
}

std::string format_eval_table(const EvalReport& r, double success_px) {
  std::string out;
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "frames %d (with overlapping composited pairs: %d); sources stitched %d, predicted %d, extrapolated %d, "
                "prior %d, missing %d\n",
                r.frames, r.frames_with_pairs, r.sources_stitched, r.sources_predicted, r.sources_extrapolated,
                r.sources_prior, r.sources_missing);
  out += buf;
  out += "alignment error, px          pairs    median       p95       max      mean\n";
  auto row = [&](const char* name, const ErrorStats& s) {
    std::snprintf(buf, sizeof(buf), "%-26s %8d %9.3f %9.3f %9.3f %9.3f\n", name, s.count, s.median, s.p95, s.max, s.mean);
    out += buf;
  };
  row("accepted pairs", r.accepted);
  row("composited pairs", r.composited);
  row("telemetry priors alone", r.priors);
  row("worst pair per frame", r.worst_composited);
  row("worst prior pair per frame", r.worst_prior);
  std::snprintf(buf, sizeof(buf), "success rate (worst pair < %.1f px): %.2f %%   priors alone: %.2f %%\n", success_px,
                100 * r.success_rate, 100 * r.prior_success_rate);
  out += buf;
  std::snprintf(buf, sizeof(buf), "jitter (second difference of corners minus truth, RMS): %.3f px over %d samples\n",
                r.jitter_px, r.jitter_samples);
  out += buf;
  std::snprintf(buf, sizeof(buf), "frame delivery (every source placed, all its pairs < %.1f px): %.2f %%   frames that "
                "dropped a source: %.2f %%\n", success_px, 100 * r.delivery_rate, 100 * r.dropped_rate);
  out += buf;
  std::snprintf(buf, sizeof(buf), "overlapping pairs accepted: %d of %d\n", r.accepted_pairs, r.true_pairs);
  out += buf;
  out += "true overlap    pairs  accepted  mean inliers\n";
  for (size_t k = 0; k < r.overlap_bin_pairs.size(); ++k) {
    std::snprintf(buf, sizeof(buf), "%3.0f-%3.0f %%   %7d  %8d  %12.1f\n", 20.0 * k, 20.0 * (k + 1), r.overlap_bin_pairs[k],
                  r.overlap_bin_accepted[k], r.overlap_bin_mean_inliers[k]);
    out += buf;
  }
  return out;
}

}  // namespace skystitch
