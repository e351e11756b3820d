#include "skystitch/eval/stitch_eval.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>

#include <Eigen/Dense>

#include "skystitch/geometry/homography.h"
#include "skystitch/io/recorded_scene.h"
#include "skystitch/sim/truth.h"

namespace skystitch {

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


// One source of a frames.jsonl record, with its truth.
struct Src {
  std::string id, status;
  bool has_truth = false, has_pano = false, has_prior = false;
  Eigen::Matrix3d g, pano, prior;
};

// Per source id, per frame (in order): the composited corners and the true ones, in panorama pixels.
struct Corners {
  bool valid = false;
  Eigen::Matrix<double, 2, 4> est, truth;
};

// Reads a scene's truth, then frames.jsonl record by record, and sums up the report.
class StitchEvaluator {
 public:
  explicit StitchEvaluator(const EvalOptions& o) : o_(o) {
    rep_.overlap_bin_pairs.assign(5, 0);
    rep_.overlap_bin_accepted.assign(5, 0);
    rep_.overlap_bin_mean_inliers.assign(5, 0.0);
  }
  Status load_truth(const std::string& scene_dir);
  Status frame(const nlohmann::json& j, const std::string& where);
  Result<EvalReport> finish(const std::string& jsonl_path);

 private:
  Status read_sources(const nlohmann::json& j, const std::string& where);
  Status score_accepted_pairs(const nlohmann::json& j, const std::string& where);
  void record_corners(const nlohmann::json& j);
  void score_true_pairs();
  const TrueOverlap& overlap_of(size_t ia, size_t ib);

  const EvalOptions& o_;
  EvalReport rep_;
  std::map<std::string, std::vector<TruthSample>> truth_;  // per UAV id, by frame
  std::map<std::string, std::pair<int, int>> size_;        // image size, from the calibration
  Extent extent_;
  std::vector<double> acc_err_, comp_err_, prior_err_, worst_comp_, worst_prior_;
  std::vector<std::pair<double, nlohmann::json>> worst_;
  std::map<std::string, std::vector<Corners>> corners_;
  int delivered_ = 0, dropped_ = 0;
  // The record being read.
  std::vector<Src> src_;
  std::map<std::string, size_t> index_;
  std::map<std::pair<size_t, size_t>, TrueOverlap> overlaps_;
  std::map<std::pair<size_t, size_t>, std::pair<bool, int>> pair_info_;  // accepted, inliers
};

Status StitchEvaluator::load_truth(const std::string& scene_dir) {
  auto scene = RecordedScene::open(scene_dir, {false, ""});
  if (!scene.ok()) return scene.status();
  auto truth_json = read_scene_truth(scene_dir);
  if (!truth_json.ok())
    return Status::error(truth_json.status().message() + " (eval needs a simulated scene with truth/)");
  for (const RecordedUav& u : scene->uavs()) {
    std::string path;
    for (const auto& t : (*truth_json)["uavs"])
      if (t.value("id", "") == u.id) path = SceneInfo::resolve(scene_dir, t.value("truth", ""));
    if (path.empty()) path = SceneInfo::resolve(scene_dir, "truth/" + u.id + ".csv");
    auto rows = read_truth_csv(path);
    if (!rows.ok()) return rows.status();
    truth_[u.id] = std::move(*rows);
    size_[u.id] = {u.calibration.intrinsics.width, u.calibration.intrinsics.height};
  }
  if (truth_json->contains("ground") && (*truth_json)["ground"].contains("extent_enu_m")) {
    const auto& e = (*truth_json)["ground"]["extent_enu_m"];
    if (e.is_object() && e.contains("e_min") && e.contains("n_min") && e.contains("e_max") && e.contains("n_max"))
      extent_ = {true, e["e_min"].get<double>(), e["n_min"].get<double>(), e["e_max"].get<double>(),
                 e["n_max"].get<double>()};
  }
  return Status();
}

// The true overlap of each pair of sources with truth, computed once per record.
const TrueOverlap& StitchEvaluator::overlap_of(size_t ia, size_t ib) {
  auto it = overlaps_.find({ia, ib});
  if (it == overlaps_.end()) {
    const Src& a = src_[ia];
    const Src& b = src_[ib];
    const auto [wa, ha] = size_[a.id];
    const auto [wb, hb] = size_[b.id];
    it = overlaps_.emplace(std::make_pair(ia, ib), true_overlap(b.g.inverse() * a.g, wa, ha, wb, hb, o_, extent_, a.g))
             .first;
  }
  return it->second;
}

Status StitchEvaluator::read_sources(const nlohmann::json& j, const std::string& where) {
  for (const auto& s : j["sources"]) {
    Src x;
    x.id = s.value("id", "");
    x.status = s.value("status", "missing");
    if (x.status == "stitched") ++rep_.sources_stitched;
    if (x.status == "predicted") ++rep_.sources_predicted;
    if (x.status == "extrapolated") ++rep_.sources_extrapolated;
    if (x.status == "prior") ++rep_.sources_prior;
    if (x.status == "missing") ++rep_.sources_missing;
    const int64_t frame = s.value("frame", int64_t{-1});
    auto t = truth_.find(x.id);
    if (t == truth_.end()) return Status::error(where + ": source \"" + x.id + "\" is not in the scene");
    if (frame >= 0 && frame < static_cast<int64_t>(t->second.size())) {
      x.g = t->second[frame].ground_from_cam;
      x.has_truth = true;
    }
    for (auto [key, out, has] : {std::tuple{"pano_from_cam", &x.pano, &x.has_pano},
                                 std::tuple{"prior_pano_from_cam", &x.prior, &x.has_prior}}) {
      if (!s.contains(key) || s[key].is_null()) continue;
      auto m = matrix_of(s[key], where + ": " + key + " of " + x.id);
      if (!m.ok()) return m.status();
      *out = *m;
      *has = true;
    }
    x.has_pano = x.has_pano && x.status != "missing";
    index_[x.id] = src_.size();
    src_.push_back(x);
  }
  return Status();
}

// Accepted pairs with their own homographies.
Status StitchEvaluator::score_accepted_pairs(const nlohmann::json& j, const std::string& where) {
  if (!j.contains("pairs")) return Status();
  const int64_t t_us = j.value("t_us", int64_t{0});
  for (const auto& p : j["pairs"]) {
    auto ia = index_.find(p.value("a", "")), ib = index_.find(p.value("b", ""));
    if (ia == index_.end() || ib == index_.end()) continue;
    const bool accepted = p.value("accepted", false);
    pair_info_[{ia->second, ib->second}] = {accepted, p.value("inliers", 0)};
    const Src& a = src_[ia->second];
    const Src& b = src_[ib->second];
    if (!accepted || !a.has_truth || !b.has_truth || !p.contains("cam_b_from_cam_a") || p["cam_b_from_cam_a"].is_null())
      continue;
    auto h = matrix_of(p["cam_b_from_cam_a"], where + ": cam_b_from_cam_a");
    if (!h.ok()) return h.status();
    const TrueOverlap& overlap = overlap_of(ia->second, ib->second);
    const double e = overlap.counts ? transfer_rms(*h, overlap) : -1.0;
    const Eigen::Matrix3d th = b.g.inverse() * a.g;
    auto angle = [](const Eigen::Matrix3d& m) { return std::atan2(m(1, 0) - m(0, 1), m(0, 0) + m(1, 1)) * 180.0 / M_PI; };
    rep_.rotations.push_back({t_us, a.id, b.id, angle(*h), angle(th)});
    if (e < 0) continue;
    acc_err_.push_back(e);
    worst_.push_back({e, {{"t_us", t_us}, {"a", a.id}, {"b", b.id}, {"error_px", e}, {"true_overlap", overlap.share},
                          {"inliers", p.value("inliers", 0)}, {"refined", p.value("refined", false)},
                          {"predicted_overlap", p.value("predicted_overlap", 0.0)}}});
  }
  return Status();
}

// Each source's composited and true corners in this record's panorama frame (for the jitter).
void StitchEvaluator::record_corners(const nlohmann::json& j) {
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
  for (const Src& x : src_) {
    Corners c;
    if (have_georef && x.has_pano && x.has_truth) {
      const auto [w, h] = size_[x.id];
      const Eigen::Matrix3d t = pano_from_ground * x.g;
      int k = 0;
      for (const Eigen::Vector2d& p :
           {Eigen::Vector2d(0, 0), Eigen::Vector2d(w - 1, 0), Eigen::Vector2d(w - 1, h - 1), Eigen::Vector2d(0, h - 1)}) {
        c.est.col(k) = apply_homography(x.pano, p);
        c.truth.col(k) = apply_homography(t, p);
        ++k;
      }
      c.valid = c.est.allFinite() && c.truth.allFinite();
    }
    corners_[x.id].push_back(c);
  }
}

// Every truly overlapping pair: composited and prior errors, acceptance by overlap, delivery.
void StitchEvaluator::score_true_pairs() {
  std::vector<double> worst_of(src_.size(), 0.0);
  double worst_c = -1, worst_p = -1;
  for (size_t ia = 0; ia < src_.size(); ++ia) {
    for (size_t ib = ia + 1; ib < src_.size(); ++ib) {
      const Src& a = src_[ia];
      const Src& b = src_[ib];
      if (!a.has_truth || !b.has_truth) continue;
      const TrueOverlap& overlap = overlap_of(ia, ib);
      if (!overlap.counts) continue;
      ++rep_.true_pairs;
      const int bin = std::min(4, static_cast<int>(overlap.share * 5));
      ++rep_.overlap_bin_pairs[bin];
      auto info = pair_info_.find({ia, ib});
      if (info != pair_info_.end() && info->second.first) {
        ++rep_.accepted_pairs;
        ++rep_.overlap_bin_accepted[bin];
        rep_.overlap_bin_mean_inliers[bin] += info->second.second;
      }
      if (a.has_pano && b.has_pano) {
        const double e = transfer_rms(b.pano.inverse() * a.pano, overlap);
        comp_err_.push_back(e);
        worst_c = std::max(worst_c, e);
        worst_of[ia] = std::max(worst_of[ia], e);
        worst_of[ib] = std::max(worst_of[ib], e);
      }
      if (a.has_prior && b.has_prior) {
        const double e = transfer_rms(b.prior.inverse() * a.prior, overlap);
        prior_err_.push_back(e);
        worst_p = std::max(worst_p, e);
      }
    }
  }
  bool all_good = !src_.empty(), any_dropped = false;
  for (size_t q = 0; q < src_.size(); ++q) {
    const bool placed = src_[q].status == "stitched" || src_[q].status == "predicted";
    any_dropped = any_dropped || !placed;
    all_good = all_good && placed && worst_of[q] < o_.success_px;
  }
  delivered_ += all_good;
  dropped_ += any_dropped;
  if (worst_c >= 0) {
    ++rep_.frames_with_pairs;
    worst_comp_.push_back(worst_c);
  }
  if (worst_p >= 0) worst_prior_.push_back(worst_p);
}

Status StitchEvaluator::frame(const nlohmann::json& j, const std::string& where) {
  if (!j.contains("sources") || !j["sources"].is_array()) return Status::error(where + ": no \"sources\" list");
  ++rep_.frames;
  src_.clear();
  index_.clear();
  overlaps_.clear();
  pair_info_.clear();
  if (Status s = read_sources(j, where); !s) return s;
  if (Status s = score_accepted_pairs(j, where); !s) return s;
  record_corners(j);
  score_true_pairs();
  return Status();
}

Result<EvalReport> StitchEvaluator::finish(const std::string& jsonl_path) {
  if (rep_.frames == 0) return Status::error(jsonl_path + ": no frames");
  for (size_t k = 0; k < rep_.overlap_bin_mean_inliers.size(); ++k)
    if (rep_.overlap_bin_accepted[k] > 0) rep_.overlap_bin_mean_inliers[k] /= rep_.overlap_bin_accepted[k];
  auto rate = [&](const std::vector<double>& worst) {
    if (worst.empty()) return 0.0;
    int ok = 0;
    for (double w : worst) ok += w < o_.success_px;
    return static_cast<double>(ok) / worst.size();
  };
  rep_.success_rate = rate(worst_comp_);
  rep_.prior_success_rate = rate(worst_prior_);
  std::sort(worst_.begin(), worst_.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
  for (size_t k = 0; k < worst_.size() && k < 20; ++k) rep_.worst_pairs.push_back(worst_[k].second);
  double jitter_sum = 0;
  for (const auto& [id, list] : corners_) {
    for (size_t k = 1; k + 1 < list.size(); ++k) {
      if (!list[k - 1].valid || !list[k].valid || !list[k + 1].valid) continue;
      const Eigen::Matrix<double, 2, 4> d2 =
          (list[k + 1].est - 2 * list[k].est + list[k - 1].est) - (list[k + 1].truth - 2 * list[k].truth + list[k - 1].truth);
      jitter_sum += d2.squaredNorm() / 4.0;
      ++rep_.jitter_samples;
    }
  }
  rep_.jitter_px = rep_.jitter_samples > 0 ? std::sqrt(jitter_sum / rep_.jitter_samples) : 0.0;
  rep_.delivery_rate = static_cast<double>(delivered_) / rep_.frames;
  rep_.dropped_rate = static_cast<double>(dropped_) / rep_.frames;
  rep_.accepted = error_stats(acc_err_);
  rep_.composited = error_stats(comp_err_);
  rep_.priors = error_stats(prior_err_);
  rep_.worst_composited = error_stats(worst_comp_);
  rep_.worst_prior = error_stats(worst_prior_);
  return rep_;
}

}  // namespace

Result<EvalReport> evaluate_stitch(const std::string& scene_dir, const std::string& out_dir, const EvalOptions& o) {
  if (Status s = o.check().status("eval"); !s) return s;
  StitchEvaluator evaluator(o);
  if (Status s = evaluator.load_truth(scene_dir); !s) return s;
  const std::string jsonl_path = out_dir + "/frames.jsonl";
  std::ifstream in(jsonl_path);
  if (!in) return Status::error(jsonl_path + ": cannot open (run skystitch stitch first)");
  std::string line;
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    if (line.empty()) continue;
    const std::string where = jsonl_path + ":" + std::to_string(line_no);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const std::exception& e) {
      return Status::error(where + ": not JSON (" + std::string(e.what()) + ")");
    }
    try {
      if (Status s = evaluator.frame(j, where); !s) return s;
    } catch (const nlohmann::json::exception& e) {  // a value of the wrong type
      return Status::error(where + ": " + e.what());
    }
  }
  return evaluator.finish(jsonl_path);
}

}  // namespace skystitch
