#include "skystitch/eval/stitch_eval.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>

#include <Eigen/Dense>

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
          {"sources", {{"stitched", sources_stitched}, {"prior", sources_prior}, {"missing", sources_missing}}},
          {"inliers_by_true_overlap", bins},
          {"worst_accepted_pairs", worst_pairs}};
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

// RMS transfer error over the true-overlap grid; negative when the true overlap is too small.
double pair_error(const Eigen::Matrix3d& est_b_from_a, const Eigen::Matrix3d& true_b_from_a, int wa, int ha, int wb,
                  int hb, const EvalOptions& o, double* overlap_share, const Extent& extent,
                  const Eigen::Matrix3d& ground_from_a) {
  double sum = 0;
  int n = 0;
  for (int r = 0; r < o.grid; ++r) {
    for (int c = 0; c < o.grid; ++c) {
      const Eigen::Vector2d x((wa - 1) * (c + 0.5) / o.grid, (ha - 1) * (r + 0.5) / o.grid);
      if (!extent.contains(ground_from_a, x)) continue;
      const Eigen::Vector3d t = true_b_from_a * Eigen::Vector3d(x.x(), x.y(), 1);
      if (!(t.z() > 0)) continue;
      const Eigen::Vector2d xt = t.head<2>() / t.z();
      if (xt.x() < 0 || xt.y() < 0 || xt.x() > wb - 1 || xt.y() > hb - 1) continue;
      const Eigen::Vector3d e = est_b_from_a * Eigen::Vector3d(x.x(), x.y(), 1);
      const double d2 = e.z() > 1e-12 ? (e.head<2>() / e.z() - xt).squaredNorm() : 1e12;
      sum += std::min(d2, 1e12);
      ++n;
    }
  }
  *overlap_share = static_cast<double>(n) / (o.grid * o.grid);
  if (*overlap_share < o.min_true_overlap) return -1;
  return std::sqrt(sum / n);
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
        double share;
        const auto [wa, ha] = size[a.id];
        const auto [wb, hb] = size[b.id];
        const double e = pair_error(*h, b.g.inverse() * a.g, wa, ha, wb, hb, o, &share, extent, a.g);
        if (e >= 0) {
          acc_err.push_back(e);
          worst.push_back({e, {{"t_us", j.value("t_us", int64_t{0})}, {"a", a.id}, {"b", b.id}, {"error_px", e},
                               {"true_overlap", share}, {"inliers", p.value("inliers", 0)},
                               {"refined", p.value("refined", false)},
                               {"predicted_overlap", p.value("predicted_overlap", 0.0)}}});
        }
      }
    }
    double worst_c = -1, worst_p = -1;
    for (size_t ia = 0; ia < src.size(); ++ia) {
      for (size_t ib = ia + 1; ib < src.size(); ++ib) {
        const Src& a = src[ia];
        const Src& b = src[ib];
        if (!a.has_truth || !b.has_truth) continue;
        const Eigen::Matrix3d t = b.g.inverse() * a.g;
        const auto [wa, ha] = size[a.id];
        const auto [wb, hb] = size[b.id];
        double share = 0;
        if (pair_error(t, t, wa, ha, wb, hb, o, &share, extent, a.g) < 0) continue;
        ++rep.true_pairs;
        const int bin = std::min(4, static_cast<int>(share * 5));
        ++rep.overlap_bin_pairs[bin];
        auto info = pair_info.find({ia, ib});
        if (info != pair_info.end() && info->second.first) {
          ++rep.accepted_pairs;
          ++rep.overlap_bin_accepted[bin];
          rep.overlap_bin_mean_inliers[bin] += info->second.second;
        }
        if (a.has_pano && b.has_pano) {
          const double e = pair_error(b.pano.inverse() * a.pano, t, wa, ha, wb, hb, o, &share, extent, a.g);
          comp_err.push_back(e);
          worst_c = std::max(worst_c, e);
        }
        if (a.has_prior && b.has_prior) {
          const double e = pair_error(b.prior.inverse() * a.prior, t, wa, ha, wb, hb, o, &share, extent, a.g);
          prior_err.push_back(e);
          worst_p = std::max(worst_p, e);
        }
      }
    }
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
  rep.accepted = error_stats(acc_err);
  rep.composited = error_stats(comp_err);
  rep.priors = error_stats(prior_err);
  rep.worst_composited = error_stats(worst_comp);
  rep.worst_prior = error_stats(worst_prior);
  return rep;
}

std::string format_eval_table(const EvalReport& r, double success_px) {
  std::string out;
  char buf[256];
  std::snprintf(buf, sizeof(buf), "frames %d (with overlapping composited pairs: %d); sources stitched %d, prior %d, missing %d\n",
                r.frames, r.frames_with_pairs, r.sources_stitched, r.sources_prior, r.sources_missing);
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
