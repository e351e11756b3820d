#include "skystitch/eval/stitch_eval.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>

#include <Eigen/Dense>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/geometry/homography.h"
#include "skystitch/io/scene.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/sim/truth.h"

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

namespace {

Result<Eigen::Matrix3d> matrix_of(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 9) return Status::error(where + ": expected 9 numbers");
  Eigen::Matrix3d m;
  for (int k = 0; k < 9; ++k) {
    if (!j[k].is_number()) return Status::error(where + ": expected 9 numbers");
    m(k / 3, k % 3) = j[k].get<double>();
  }
  return m;
}

// The ground the texture covers (E, N metres): points outside it show the fill colour, which no
// method can align, so the true overlap is restricted to the textured ground.
struct Extent {
  bool valid = false;
  double e0 = 0, n0 = 0, e1 = 0, n1 = 0;
  bool contains(const Eigen::Matrix3d& ground_from_cam, const Eigen::Vector2d& x) const {
    if (!valid) return true;
    const Eigen::Vector3d g = ground_from_cam * Eigen::Vector3d(x.x(), x.y(), 1);
    const double e = g.x() / g.z(), n = g.y() / g.z();
    return e >= e0 && e <= e1 && n >= n0 && n <= n1;
  }
};

// The true overlap of a pair: the grid points x of image a whose true image in b lies inside b
// (and on the textured ground), with those true images.
struct TrueOverlap {
  std::vector<Eigen::Vector2d> points_a, points_b;
  double share = 0.0;  // of the grid
  bool counts = false; // share >= min_true_overlap
};

TrueOverlap true_overlap(const Eigen::Matrix3d& true_b_from_a, int wa, int ha, int wb, int hb, const EvalOptions& o,
                         const Extent& extent, const Eigen::Matrix3d& ground_from_a) {
  TrueOverlap t;
  for (int r = 0; r < o.grid; ++r) {
    for (int c = 0; c < o.grid; ++c) {
      const Eigen::Vector2d x((wa - 1) * (c + 0.5) / o.grid, (ha - 1) * (r + 0.5) / o.grid);
      if (!extent.contains(ground_from_a, x)) continue;
      const Eigen::Vector3d y = true_b_from_a * Eigen::Vector3d(x.x(), x.y(), 1);
      if (!(y.z() > 0)) continue;
      const Eigen::Vector2d xt = y.head<2>() / y.z();
      if (xt.x() < 0 || xt.y() < 0 || xt.x() > wb - 1 || xt.y() > hb - 1) continue;
      t.points_a.push_back(x);
      t.points_b.push_back(xt);
    }
  }
  t.share = static_cast<double>(t.points_a.size()) / (o.grid * o.grid);
  t.counts = !t.points_a.empty() && t.share >= o.min_true_overlap;
  return t;
}

// RMS of |est_b_from_a x - (true) x| over a pair's true overlap, pixels of b.
double transfer_rms(const Eigen::Matrix3d& est_b_from_a, const TrueOverlap& t) {
  double sum = 0;
  for (size_t k = 0; k < t.points_a.size(); ++k) {
    const Eigen::Vector3d e = est_b_from_a * Eigen::Vector3d(t.points_a[k].x(), t.points_a[k].y(), 1);
    const double d2 = e.z() > 1e-12 ? (e.head<2>() / e.z() - t.points_b[k]).squaredNorm() : 1e12;
    sum += std::min(d2, 1e12);
  }
  return std::sqrt(sum / static_cast<double>(t.points_a.size()));
}

}  // namespace

Result<EvalReport> evaluate_stitch(const std::string& scene_dir, const std::string& out_dir, const EvalOptions& o) {
  auto scene = read_scene(scene_dir);
  if (!scene.ok()) return scene.status();
  auto truth_json = read_scene_truth(scene_dir);
  if (!truth_json.ok())
    return Status::error(truth_json.status().message() + " (eval needs a simulated scene with truth/)");
  // Truth per UAV id, indexed by frame; image size from the calibration.
  std::map<std::string, std::vector<TruthSample>> truth;
  std::map<std::string, std::pair<int, int>> size;
  for (const SceneUav& u : scene->uavs) {
    std::string path;
    for (const auto& t : (*truth_json)["uavs"])
      if (t.value("id", "") == u.id) path = SceneInfo::resolve(scene_dir, t.value("truth", ""));
    if (path.empty()) path = SceneInfo::resolve(scene_dir, "truth/" + u.id + ".csv");
    auto rows = read_truth_csv(path);
    if (!rows.ok()) return rows.status();
    truth[u.id] = std::move(*rows);
    auto cal = read_calibration(SceneInfo::resolve(scene_dir, u.calibration));
    if (!cal.ok()) return cal.status();
    size[u.id] = {cal->intrinsics.width, cal->intrinsics.height};
  }
  Extent extent;
  if (truth_json->contains("ground") && (*truth_json)["ground"].contains("extent_enu_m")) {
    const auto& e = (*truth_json)["ground"]["extent_enu_m"];
    if (e.is_object() && e.contains("e_min") && e.contains("n_min") && e.contains("e_max") && e.contains("n_max"))
      extent = {true, e["e_min"].get<double>(), e["n_min"].get<double>(), e["e_max"].get<double>(), e["n_max"].get<double>()};
  }
  const std::string jsonl_path = out_dir + "/frames.jsonl";
  std::ifstream in(jsonl_path);
  if (!in) return Status::error(jsonl_path + ": cannot open (run skystitch stitch first)");

  EvalReport rep;
  rep.overlap_bin_pairs.assign(5, 0);
  rep.overlap_bin_accepted.assign(5, 0);
  rep.overlap_bin_mean_inliers.assign(5, 0.0);
  std::vector<double> acc_err, comp_err, prior_err, worst_comp, worst_prior;
  std::vector<std::pair<double, nlohmann::json>> worst;
  // Per source id, per frame (in order): the composited corners and the true ones, in panorama pixels.
  struct Corners {
    bool valid = false;
    Eigen::Matrix<double, 2, 4> est, truth;
  };
  std::map<std::string, std::vector<Corners>> corners;
  int delivered = 0, dropped = 0;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty()) continue;
    const std::string where = jsonl_path + ":" + std::to_string(line_no);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const std::exception& e) {
      return Status::error(where + ": not JSON (" + std::string(e.what()) + ")");
    }
    if (!j.contains("sources") || !j["sources"].is_array()) return Status::error(where + ": no \"sources\" list");
    ++rep.frames;
    struct Src {
      std::string id, status;
      bool has_truth = false, has_pano = false, has_prior = false;
      Eigen::Matrix3d g, pano, prior;
    };
    std::vector<Src> src;
    std::map<std::string, size_t> index;
    for (const auto& s : j["sources"]) {
      Src x;
      x.id = s.value("id", "");
      x.status = s.value("status", "missing");
      if (x.status == "stitched") ++rep.sources_stitched;
      if (x.status == "predicted") ++rep.sources_predicted;
      if (x.status == "extrapolated") ++rep.sources_extrapolated;
      if (x.status == "prior") ++rep.sources_prior;
      if (x.status == "missing") ++rep.sources_missing;
      const int64_t frame = s.value("frame", int64_t{-1});
      auto t = truth.find(x.id);
      if (t == truth.end()) return Status::error(where + ": source \"" + x.id + "\" is not in the scene");
      if (frame >= 0 && frame < static_cast<int64_t>(t->second.size())) {
        x.g = t->second[frame].ground_from_cam;
        x.has_truth = true;
      }
      if (s.contains("pano_from_cam") && !s["pano_from_cam"].is_null()) {
        auto m = matrix_of(s["pano_from_cam"], where + ": pano_from_cam of " + x.id);
        if (!m.ok()) return m.status();
        x.pano = *m;
        x.has_pano = x.status != "missing";
      }
      if (s.contains("prior_pano_from_cam") && !s["prior_pano_from_cam"].is_null()) {
        auto m = matrix_of(s["prior_pano_from_cam"], where + ": prior_pano_from_cam of " + x.id);
        if (!m.ok()) return m.status();
        x.prior = *m;
        x.has_prior = true;
      }
      index[x.id] = src.size();
      src.push_back(x);
    }
    // The true overlap of each pair of sources with truth, computed once per frame.
    std::map<std::pair<size_t, size_t>, TrueOverlap> overlaps;
    auto overlap_of = [&](size_t ia, size_t ib) -> const TrueOverlap& {
      auto it = overlaps.find({ia, ib});
      if (it == overlaps.end()) {
        const Src& a = src[ia];
        const Src& b = src[ib];
        const auto [wa, ha] = size[a.id];
        const auto [wb, hb] = size[b.id];
        it = overlaps.emplace(std::make_pair(ia, ib), true_overlap(b.g.inverse() * a.g, wa, ha, wb, hb, o, extent, a.g))
                 .first;
      }
      return it->second;
    };
    // Accepted pairs with their own homographies.
    std::map<std::pair<size_t, size_t>, std::pair<bool, int>> pair_info;  // accepted, inliers
    if (j.contains("pairs")) {
      for (const auto& p : j["pairs"]) {
        auto ia = index.find(p.value("a", "")), ib = index.find(p.value("b", ""));
        if (ia == index.end() || ib == index.end()) continue;
        const bool accepted = p.value("accepted", false);
        pair_info[{ia->second, ib->second}] = {accepted, p.value("inliers", 0)};
        const Src& a = src[ia->second];
        const Src& b = src[ib->second];
        if (!accepted || !a.has_truth || !b.has_truth || !p.contains("cam_b_from_cam_a") ||
            p["cam_b_from_cam_a"].is_null())
          continue;
        auto h = matrix_of(p["cam_b_from_cam_a"], where + ": cam_b_from_cam_a");
        if (!h.ok()) return h.status();
        const TrueOverlap& overlap = overlap_of(ia->second, ib->second);
        const double e = overlap.counts ? transfer_rms(*h, overlap) : -1.0;
        const double share = overlap.share;
        const Eigen::Matrix3d th = b.g.inverse() * a.g;
        auto angle = [](const Eigen::Matrix3d& m) {
          return std::atan2(m(1, 0) - m(0, 1), m(0, 0) + m(1, 1)) * 180.0 / M_PI;
        };
        rep.rotations.push_back({j.value("t_us", int64_t{0}), a.id, b.id, angle(*h), angle(th)});
        if (e >= 0) {
          acc_err.push_back(e);
          worst.push_back({e, {{"t_us", j.value("t_us", int64_t{0})}, {"a", a.id}, {"b", b.id}, {"error_px", e},
                               {"true_overlap", share}, {"inliers", p.value("inliers", 0)},
                               {"refined", p.value("refined", false)},
                               {"predicted_overlap", p.value("predicted_overlap", 0.0)}}});
        }
      }
    }
    // Panorama frame of this record, for the truth's corners.
    bool have_georef = false;
    Eigen::Matrix3d pano_from_ground = Eigen::Matrix3d::Identity();
    if (j.contains("georef") && j["georef"].contains("E0_m") && j["georef"].contains("N0_m") &&
        j["georef"].contains("gsd_m")) {
      const double e0 = j["georef"]["E0_m"].get<double>(), n0 = j["georef"]["N0_m"].get<double>();
      const double gsd = j["georef"]["gsd_m"].get<double>();
      if (gsd > 0) {
        pano_from_ground << 1 / gsd, 0, -e0 / gsd, 0, -1 / gsd, n0 / gsd, 0, 0, 1;
        have_georef = true;
      }
    }
    for (const Src& x : src) {
      Corners c;
      if (have_georef && x.has_pano && x.has_truth) {
        const auto [w, h] = size[x.id];
        const Eigen::Matrix3d t = pano_from_ground * x.g;
        int k = 0;
        for (const Eigen::Vector2d& p : {Eigen::Vector2d(0, 0), Eigen::Vector2d(w - 1, 0), Eigen::Vector2d(w - 1, h - 1),
                                         Eigen::Vector2d(0, h - 1)}) {
          c.est.col(k) = apply_homography(x.pano, p);
          c.truth.col(k) = apply_homography(t, p);
          ++k;
        }
        c.valid = c.est.allFinite() && c.truth.allFinite();
      }
      corners[x.id].push_back(c);
    }
    std::vector<double> worst_of(src.size(), 0.0);
    double worst_c = -1, worst_p = -1;
    for (size_t ia = 0; ia < src.size(); ++ia) {
      for (size_t ib = ia + 1; ib < src.size(); ++ib) {
        const Src& a = src[ia];
        const Src& b = src[ib];
        if (!a.has_truth || !b.has_truth) continue;
        const TrueOverlap& overlap = overlap_of(ia, ib);
        if (!overlap.counts) continue;
        ++rep.true_pairs;
        const int bin = std::min(4, static_cast<int>(overlap.share * 5));
        ++rep.overlap_bin_pairs[bin];
        auto info = pair_info.find({ia, ib});
        if (info != pair_info.end() && info->second.first) {
          ++rep.accepted_pairs;
          ++rep.overlap_bin_accepted[bin];
          rep.overlap_bin_mean_inliers[bin] += info->second.second;
        }
        if (a.has_pano && b.has_pano) {
          const double e = transfer_rms(b.pano.inverse() * a.pano, overlap);
          comp_err.push_back(e);
          worst_c = std::max(worst_c, e);
          worst_of[ia] = std::max(worst_of[ia], e);
          worst_of[ib] = std::max(worst_of[ib], e);
        }
        if (a.has_prior && b.has_prior) {
          const double e = transfer_rms(b.prior.inverse() * a.prior, overlap);
          prior_err.push_back(e);
          worst_p = std::max(worst_p, e);
        }
      }
    }
    bool all_good = !src.empty(), any_dropped = false;
    for (size_t q = 0; q < src.size(); ++q) {
      const bool placed = src[q].status == "stitched" || src[q].status == "predicted";
      any_dropped = any_dropped || !placed;
      all_good = all_good && placed && worst_of[q] < o.success_px;
    }
    delivered += all_good;
    dropped += any_dropped;
    if (worst_c >= 0) {
      ++rep.frames_with_pairs;
      worst_comp.push_back(worst_c);
    }
    if (worst_p >= 0) worst_prior.push_back(worst_p);
  }
  if (rep.frames == 0) return Status::error(jsonl_path + ": no frames");
  for (size_t k = 0; k < rep.overlap_bin_mean_inliers.size(); ++k)
    if (rep.overlap_bin_accepted[k] > 0) rep.overlap_bin_mean_inliers[k] /= rep.overlap_bin_accepted[k];
  auto rate = [&](const std::vector<double>& worst) {
    if (worst.empty()) return 0.0;
    int ok = 0;
    for (double w : worst) ok += w < o.success_px;
    return static_cast<double>(ok) / worst.size();
  };
  rep.success_rate = rate(worst_comp);
  rep.prior_success_rate = rate(worst_prior);
  std::sort(worst.begin(), worst.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
  for (size_t k = 0; k < worst.size() && k < 20; ++k) rep.worst_pairs.push_back(worst[k].second);
  double jitter_sum = 0;
  for (const auto& [id, list] : corners) {
    for (size_t k = 1; k + 1 < list.size(); ++k) {
      if (!list[k - 1].valid || !list[k].valid || !list[k + 1].valid) continue;
      const Eigen::Matrix<double, 2, 4> d2 =
          (list[k + 1].est - 2 * list[k].est + list[k - 1].est) - (list[k + 1].truth - 2 * list[k].truth + list[k - 1].truth);
      jitter_sum += d2.squaredNorm() / 4.0;
      ++rep.jitter_samples;
    }
  }
  rep.jitter_px = rep.jitter_samples > 0 ? std::sqrt(jitter_sum / rep.jitter_samples) : 0.0;
  rep.delivery_rate = static_cast<double>(delivered) / rep.frames;
  rep.dropped_rate = static_cast<double>(dropped) / rep.frames;
  rep.accepted = error_stats(acc_err);
  rep.composited = error_stats(comp_err);
  rep.priors = error_stats(prior_err);
  rep.worst_composited = error_stats(worst_comp);
  rep.worst_prior = error_stats(worst_prior);
  return rep;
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
