// The joint least squares of global_alignment.h: Levenberg-Marquardt over every placed source's
// homography, with robust pair weights and the scale held to the altitude.
#include "skystitch/align/joint_solve.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <Eigen/Dense>

#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/polygon.h"

namespace skystitch {
namespace align_detail {

namespace {

Eigen::Matrix<double, 2, 8> jacobian(const Eigen::Matrix3d& h, const Eigen::Vector2d& p,
                                     Eigen::Vector2d* value) {
  const double x = p.x(), y = p.y();
  const Eigen::Vector3d q = h * Eigen::Vector3d(x, y, 1);
  const double w = 1.0 / q.z();
  const double u = q.x() * w, v = q.y() * w;
  *value = Eigen::Vector2d(u, v);
  Eigen::Matrix<double, 2, 8> j;
  j << x * w, y * w, w, 0, 0, 0, -u * x * w, -u * y * w, 0, 0, 0, x * w, y * w, w, -v * x * w, -v * y * w;
  return j;
}

// The footprint's four corners (the first four prior points) through h, without the horizon
// check of transform_polygon: the area's sign then says whether h folds them.
Polygon footprint_quad(const Eigen::Matrix3d& h, const std::vector<Eigen::Vector2d>& pts) {
  Polygon q;
  for (int k = 0; k < 4; ++k) q.push_back(apply_homography(h, pts[k]));
  return q;
}

// A prior's constraint on one source: its image centre where the prior puts it (weight
// 1 / prior_sigma_px: GPS), and each corner's offset from the centre as the prior has it (weight
// 1 / (prior_shape_sigma * footprint radius): attitude and altitude errors change a footprint's shape
// far less than GPS moves it). Without the shape terms the formation as a whole could bend (a
// common perspective change keeps every pair consistent) at almost no cost.
struct PriorTerm {
  Eigen::Vector2d point, centre;
  bool relative = false;
  double weight = 0.0;
};

std::vector<PriorTerm> prior_terms(const SourcePrior& p, const AlignOptions& o) {
  const std::vector<Eigen::Vector2d> pts = prior_points(p);
  const Eigen::Vector2d centre = pts.back();
  const Eigen::Vector2d pc = apply_homography(p.pano_from_cam, centre);
  double radius = 0;
  for (size_t k = 0; k + 1 < pts.size(); ++k)
    radius += (apply_homography(p.pano_from_cam, pts[k]) - pc).norm();
  radius = std::max(1.0, radius / static_cast<double>(pts.size() - 1));
  std::vector<PriorTerm> terms{
      {centre, centre, false, 1.0 / (p.sigma_px > 0 ? p.sigma_px : o.prior_sigma_px)}};
  for (size_t k = 0; k + 1 < pts.size(); ++k)
    terms.push_back({pts[k], centre, true, 1.0 / (o.prior_shape_sigma * radius)});
  return terms;
}

Eigen::Vector2d prior_residual(const Eigen::Matrix3d& pano, const SourcePrior& p, const PriorTerm& t) {
  Eigen::Vector2d r = apply_homography(pano, t.point) - apply_homography(p.pano_from_cam, t.point);
  if (t.relative) r -= apply_homography(pano, t.centre) - apply_homography(p.pano_from_cam, t.centre);
  return r;
}

// The joint least squares over the placed sources' homographies (8 parameters each): pairs,
// temporal priors and telemetry priors, as a cost and its normal equations.
class JointProblem {
 public:
  JointProblem(const std::vector<SourcePrior>& priors, const std::vector<PairConstraint>& pairs,
               const std::vector<SourceState>& state, const AlignOptions& o)
      : priors_(priors),
        pairs_(pairs),
        o_(o),
        var_(priors.size(), -1),
        wp_(1.0 / o.pair_sigma_px),
        wt_(1.0 / o.temporal_sigma_px) {
    for (size_t s = 0; s < priors.size(); ++s)
      if (state[s] != SourceState::kMissing) var_[s] = nv_++;
  }
  int variables() const { return nv_; }
  // Pulls the mean footprint scale of the `held` sources (linear, against their priors) to `target`
  // with one residual of that weight (hold_scales); weight 0: off.
  void set_scale_hold(std::vector<char> held, double target, double weight) {
    held_ = std::move(held);
    scale_target_ = target;
    scale_weight_ = weight;
  }

  double cost(const std::vector<Eigen::Matrix3d>& pano) const {
    double c = 0;
    for (const PairConstraint& p : pairs_) {
      if (var_[p.a] < 0 || var_[p.b] < 0) continue;
      const double w2 = p.weight * pair_w2(p);
      for (size_t k = 0; k < p.points_a.size(); ++k) {
        const Eigen::Vector2d d =
            apply_homography(pano[p.a], p.points_a[k]) - apply_homography(pano[p.b], pair_partner(p, k));
        c += w2 * point_weight(p, k) * d.squaredNorm();
      }
    }
    if (scale_weight_ > 0) {
      const double r = scale_weight_ * (mean_scale(pano, nullptr) - scale_target_);
      c += r * r;
    }
    for (size_t s = 0; s < priors_.size(); ++s) {
      if (var_[s] < 0) continue;
      if (priors_[s].valid)
        for (const PriorTerm& t : prior_terms(priors_[s], o_))
          c += t.weight * t.weight * prior_residual(pano[s], priors_[s], t).squaredNorm();
      if (!priors_[s].valid && priors_[s].centre_valid)
        c += centre_w2(priors_[s]) *
             (apply_homography(pano[s], centre_of(priors_[s])) - priors_[s].centre).squaredNorm();
      if (priors_[s].temporal_valid)
        for (const Eigen::Vector2d& x : prior_points(priors_[s]))
          c += wt_ * wt_ *
               (apply_homography(pano[s], x) - apply_homography(priors_[s].temporal_pano_from_cam, x))
                   .squaredNorm();
    }
    return c;
  }

  void normal_equations(const std::vector<Eigen::Matrix3d>& pano, Eigen::MatrixXd* jtj,
                        Eigen::VectorXd* jtr) const {
    *jtj = Eigen::MatrixXd::Zero(8 * nv_, 8 * nv_);
    *jtr = Eigen::VectorXd::Zero(8 * nv_);
    add_pairs(pano, jtj, jtr);
    add_temporal_priors(pano, jtj, jtr);
    add_telemetry_priors(pano, jtj, jtr);
    if (scale_weight_ > 0) {
      Eigen::VectorXd row = Eigen::VectorXd::Zero(8 * nv_);
      const double r = scale_weight_ * (mean_scale(pano, &row) - scale_target_);
      row *= scale_weight_;
      *jtj += row * row.transpose();
      *jtr += row * r;
    }
  }

  // The held sources' mean linear scale against their priors (the square root of the footprint
  // quadrilateral's area ratio; a source whose footprint folds is left out of the mean);
  // `gradient` (8 per variable, optional) gets its derivative added.
  double mean_scale(const std::vector<Eigen::Matrix3d>& pano, Eigen::VectorXd* gradient) const {
    std::vector<std::pair<int, Eigen::Matrix<double, 1, 8>>> rows;  // variable, d scale / d parameters
    double sum = 0;
    for (size_t s = 0; s < priors_.size(); ++s) {
      if (s >= held_.size() || !held_[s] || var_[s] < 0) continue;
      const std::vector<Eigen::Vector2d> pts = prior_points(priors_[s]);
      Polygon c(4);
      Eigen::Matrix<double, 2, 8> jc[4];
      for (int k = 0; k < 4; ++k) jc[k] = jacobian(pano[s], pts[k], &c[k]);
      const double area = signed_area(c), area0 = signed_area(footprint_quad(priors_[s].pano_from_cam, pts));
      if (area0 == 0 || area / area0 <= 0) continue;
      const double scale = std::sqrt(area / area0);
      sum += scale;
      // d area / d corner k = 0.5 (y[k+1] - y[k-1], x[k-1] - x[k+1]); d scale / d area = scale / (2 area).
      Eigen::Matrix<double, 1, 8> d = Eigen::Matrix<double, 1, 8>::Zero();
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector2d& next = c[(k + 1) % 4];
        const Eigen::Vector2d& prev = c[(k + 3) % 4];
        d += Eigen::RowVector2d(0.5 * (next.y() - prev.y()), 0.5 * (prev.x() - next.x())) * jc[k];
      }
      rows.emplace_back(var_[s], (scale / (2 * area)) * d);
    }
    if (rows.empty()) return scale_target_;
    const double n = static_cast<double>(rows.size());
    if (gradient != nullptr)
      for (const auto& [v, d] : rows) gradient->segment<8>(8 * v) += d.transpose() / n;
    return sum / n;
  }

  // `delta` applied to every placed source's 8 parameters.
  std::vector<Eigen::Matrix3d> moved(const std::vector<Eigen::Matrix3d>& pano,
                                     const Eigen::VectorXd& delta) const {
    std::vector<Eigen::Matrix3d> next = pano;
    for (size_t s = 0; s < pano.size(); ++s) {
      if (var_[s] < 0) continue;
      for (int k = 0; k < 8; ++k) next[s](k / 3, k % 3) += delta(8 * var_[s] + k);
    }
    return next;
  }

 private:
  // A pair is trusted to its own measured residual where that is worse than pair_sigma_px: pairs
  // that disagree with each other (lens distortion, parallax over trees) then weigh less against
  // the priors. They still pull: shrinking the whole formation shrinks every pair's disagreement in
  // panorama pixels (the Brighton survey would end at 0.84-0.92 of its telemetry's footprint area
  // on homography samples, 0.95-0.98 on its correspondences), which hold_scales() stops.
  double pair_w2(const PairConstraint& p) const {
    const double w = pair_sigma_inv(p);
    const size_t k = static_cast<size_t>(&p - pairs_.data());
    return w * w * (robust_.empty() ? 1.0 : robust_[k]);
  }
  double pair_sigma_inv(const PairConstraint& p) const {
    return p.sigma_px > o_.pair_sigma_px ? 1.0 / p.sigma_px : wp_;
  }
  double point_weight(const PairConstraint& p, size_t q) const {
    const size_t k = static_cast<size_t>(&p - pairs_.data());
    return k < robust_points_.size() && q < robust_points_[k].size() ? robust_points_[k][q] : 1.0;
  }

 public:
  // A pair of overlap samples that disagrees with the solution beyond 3 of its sigmas (RMS over its
  // samples) weighs as a Cauchy loss would have it: (3 sigma / residual)^2; the rest keep their
  // weight. A pair of correspondences is weighed point by point instead, each as a Cauchy loss of
  // scale 1.5 sigma would have it (1 / (1 + (r / 1.5 sigma)^2)): a point on a tree, far off the
  // ground's plane, loses its pull and the rest of its pair keeps it. False when nothing changed
  // (the weights then stay as they were).
  bool reweigh_pairs(const std::vector<Eigen::Matrix3d>& pano) {
    std::vector<double> robust(pairs_.size(), 1.0);
    std::vector<std::vector<double>> points(pairs_.size());
    bool any = false;
    for (size_t k = 0; k < pairs_.size(); ++k) {
      const PairConstraint& p = pairs_[k];
      if (var_[p.a] < 0 || var_[p.b] < 0 || p.points_a.empty()) continue;
      const double sigma = 1.0 / pair_sigma_inv(p);
      std::vector<double> r(p.points_a.size());
      double sum = 0;
      for (size_t q = 0; q < r.size(); ++q) {
        const Eigen::Vector2d d =
            apply_homography(pano[p.a], p.points_a[q]) - apply_homography(pano[p.b], pair_partner(p, q));
        r[q] = d.norm();
        sum += r[q] * r[q];
      }
      if (!p.points_b.empty()) {
        points[k].resize(r.size());
        for (size_t q = 0; q < r.size(); ++q) {
          const double before = point_weight(p, q);
          points[k][q] = 1.0 / (1.0 + (r[q] / (1.5 * sigma)) * (r[q] / (1.5 * sigma)));
          any = any || std::abs(points[k][q] - before) > 0.05;
        }
        continue;
      }
      const double rms = std::sqrt(sum / static_cast<double>(r.size()));
      if (rms > 3.0 * sigma) {
        robust[k] = (3.0 * sigma / rms) * (3.0 * sigma / rms);
        any = true;
      }
    }
    if (any) {
      robust_ = std::move(robust);
      robust_points_ = std::move(points);
    }
    return any;
  }

 private:
  void add_pairs(const std::vector<Eigen::Matrix3d>& pano, Eigen::MatrixXd* jtj, Eigen::VectorXd* jtr) const {
    for (const PairConstraint& p : pairs_) {
      const int va = var_[p.a], vb = var_[p.b];
      if (va < 0 || vb < 0) continue;
      for (size_t k = 0; k < p.points_a.size(); ++k) {
        const double w2 = p.weight * pair_w2(p) * point_weight(p, k);
        Eigen::Vector2d ua, ub;
        const Eigen::Matrix<double, 2, 8> ja = jacobian(pano[p.a], p.points_a[k], &ua);
        const Eigen::Matrix<double, 2, 8> jb = -jacobian(pano[p.b], pair_partner(p, k), &ub);
        const Eigen::Vector2d res = ua - ub;
        jtj->block<8, 8>(8 * va, 8 * va) += w2 * ja.transpose() * ja;
        jtj->block<8, 8>(8 * vb, 8 * vb) += w2 * jb.transpose() * jb;
        jtj->block<8, 8>(8 * va, 8 * vb) += w2 * ja.transpose() * jb;
        jtj->block<8, 8>(8 * vb, 8 * va) += w2 * jb.transpose() * ja;
        jtr->segment<8>(8 * va) += w2 * ja.transpose() * res;
        jtr->segment<8>(8 * vb) += w2 * jb.transpose() * res;
      }
    }
  }
  void add_temporal_priors(const std::vector<Eigen::Matrix3d>& pano, Eigen::MatrixXd* jtj,
                           Eigen::VectorXd* jtr) const {
    for (size_t s = 0; s < priors_.size(); ++s) {
      const int v = var_[s];
      if (v < 0 || !priors_[s].temporal_valid) continue;
      for (const Eigen::Vector2d& x : prior_points(priors_[s])) {
        Eigen::Vector2d u;
        const Eigen::Matrix<double, 2, 8> j = jacobian(pano[s], x, &u);
        const Eigen::Vector2d res = u - apply_homography(priors_[s].temporal_pano_from_cam, x);
        jtj->block<8, 8>(8 * v, 8 * v) += wt_ * wt_ * j.transpose() * j;
        jtr->segment<8>(8 * v) += wt_ * wt_ * j.transpose() * res;
      }
    }
  }
  static Eigen::Vector2d centre_of(const SourcePrior& p) {
    return {0.5 * (p.width - 1), 0.5 * (p.height - 1)};
  }
  double centre_w2(const SourcePrior& p) const {
    const double sigma = p.sigma_px > 0 ? p.sigma_px : o_.prior_sigma_px;
    return 1.0 / (sigma * sigma);
  }
  void add_telemetry_priors(const std::vector<Eigen::Matrix3d>& pano, Eigen::MatrixXd* jtj,
                            Eigen::VectorXd* jtr) const {
    for (size_t s = 0; s < priors_.size(); ++s) {
      const int v = var_[s];
      if (v >= 0 && !priors_[s].valid && priors_[s].centre_valid) {  // a flagged source's GPS centre alone
        Eigen::Vector2d u;
        const Eigen::Matrix<double, 2, 8> j = jacobian(pano[s], centre_of(priors_[s]), &u);
        const double w2 = centre_w2(priors_[s]);
        jtj->block<8, 8>(8 * v, 8 * v) += w2 * j.transpose() * j;
        jtr->segment<8>(8 * v) += w2 * j.transpose() * (u - priors_[s].centre);
      }
      if (v < 0 || !priors_[s].valid) continue;
      for (const PriorTerm& t : prior_terms(priors_[s], o_)) {
        Eigen::Vector2d u, uc;
        Eigen::Matrix<double, 2, 8> j = jacobian(pano[s], t.point, &u);
        if (t.relative) j -= jacobian(pano[s], t.centre, &uc);
        const Eigen::Vector2d res = prior_residual(pano[s], priors_[s], t);
        const double w2 = t.weight * t.weight;
        jtj->block<8, 8>(8 * v, 8 * v) += w2 * j.transpose() * j;
        jtr->segment<8>(8 * v) += w2 * j.transpose() * res;
      }
    }
  }

  const std::vector<SourcePrior>& priors_;
  const std::vector<PairConstraint>& pairs_;
  const AlignOptions& o_;

  std::vector<int> var_;
  int nv_ = 0;
  double wp_, wt_;
  std::vector<char> held_;
  double scale_target_ = 1.0, scale_weight_ = 0.0;
  std::vector<double> robust_;  // per pair: its weight's share left by reweigh_pairs()
  std::vector<std::vector<double>> robust_points_;  // per pair of correspondences, per point: the same
};

// Levenberg-Marquardt from the spanning-tree chain: the common (gauge) motion of the formation is
// only weakly held by the priors and is curved in these parameters, so plain Gauss-Newton
// overshoots along it.
void solve_jointly(const JointProblem& problem, const AlignOptions& o, AlignReport* r) {
  r->steps = 0;
  if (problem.variables() == 0) return;
  const int dim = 8 * problem.variables();
  double current = problem.cost(r->pano_from_cam);
  double lambda = 1e-6;
  for (int attempt = 0; attempt < 4 * o.gauss_newton_steps && r->steps < o.gauss_newton_steps; ++attempt) {
    Eigen::MatrixXd jtj;
    Eigen::VectorXd jtr;
    problem.normal_equations(r->pano_from_cam, &jtj, &jtr);
    // Jacobi scaling: the 8 entries of a homography differ by orders of magnitude in scale.
    const Eigen::VectorXd scale = jtj.diagonal().cwiseMax(1e-30).cwiseSqrt().cwiseInverse();
    const Eigen::MatrixXd scaled = scale.asDiagonal() * jtj * scale.asDiagonal();
    const Eigen::VectorXd rhs = -(scale.asDiagonal() * jtr);
    bool improved = false;
    for (; lambda < 1e6; lambda *= 10) {
      const Eigen::MatrixXd a = scaled + lambda * Eigen::MatrixXd::Identity(dim, dim);
      const Eigen::VectorXd delta = scale.asDiagonal() * a.ldlt().solve(rhs);
      if (!delta.allFinite()) continue;
      std::vector<Eigen::Matrix3d> next = problem.moved(r->pano_from_cam, delta);
      const double c = problem.cost(next);
      if (c < current) {
        const bool converged = current - c < 1e-9 * (1 + current);
        r->pano_from_cam = std::move(next);
        current = c;
        ++r->steps;
        lambda = std::max(1e-9, lambda * 0.1);
        improved = !converged;
        break;
      }
    }
    if (!improved) break;
  }
}

// The scale tied to the altitude: where the sources' mean size is off their priors' by more than
// max_scale_error, one residual pulls that mean to the edge of the allowed band, ten times harder
// each round, and the solve runs on until it is within (at most 5 rounds). The mean, not each
// source: one frame's altitude noise scatters the priors' sizes about the truth, and exact pairs
// must not be bent to follow that scatter; nor are the footprints' shapes stiffened (an earlier
// version held every shape prior harder, and that bent pairs over non-flat ground).
void hold_scales(const std::vector<SourcePrior>& priors, const AlignOptions& o, JointProblem& problem,
                 AlignReport* r) {
  if (o.max_scale_error <= 0) return;
  const size_t n = priors.size();
  // A source the temporal filter carries keeps its scale from frame to frame (its flow), tied to
  // the altitude slowly through its prior: one frame's altitude noise must not jerk it.
  std::vector<char> held(n, 0);
  for (size_t s = 0; s < n; ++s)
    held[s] = r->state[s] != SourceState::kMissing && priors[s].valid && !priors[s].temporal_valid;
  int steps = r->steps;
  double weight = 100.0;
  for (int round = 0; round < 5; ++round) {
    double sum = 0;
    int count = 0;
    for (size_t s = 0; s < n; ++s) {
      if (!held[s]) continue;
      sum += scale_against_prior(r->pano_from_cam[s], priors[s]);
      ++count;
    }
    const double off = count > 0 ? sum / count - 1.0 : 0.0;
    if (count == 0 || std::abs(off) <= o.max_scale_error) break;
    if (round == 0) r->scale_held = count;
    weight *= 10.0;
    // The target a little inside the band, so that the held mean ends within it.
    problem.set_scale_hold(held, 1.0 + std::copysign(0.9 * o.max_scale_error, off), weight);
    solve_jointly(problem, o, r);
    steps += r->steps;
  }
  r->steps = steps;
}

}  // namespace

void solve_joint(const std::vector<SourcePrior>& priors, const std::vector<PairConstraint>& pairs,
                 const AlignOptions& o, AlignReport* report) {
  AlignReport& r = *report;
  const int n = static_cast<int>(priors.size());
  JointProblem problem(priors, pairs, r.state, o);
  // The chain composes homographies, so on pairs that disagree with each other (a real lens, trees)
  // it can start far from the solution (footprints shrunk or bent along the tree); where the
  // telemetry places every source at a lower cost, the solve starts there instead.
  std::vector<Eigen::Matrix3d> from_priors = r.pano_from_cam;
  for (int s = 0; s < n; ++s)
    if (r.state[s] != SourceState::kMissing && (priors[s].valid || priors[s].start_only))
      from_priors[s] = priors[s].pano_from_cam;
  if (problem.cost(from_priors) < problem.cost(r.pano_from_cam)) r.pano_from_cam = std::move(from_priors);
  solve_jointly(problem, o, &r);
  // Pairs that disagree with the rest (a wrong plane over trees, repeated texture) lose weight.
  for (int round = 0; round < 3; ++round) {
    const int steps = r.steps;
    if (!problem.reweigh_pairs(r.pano_from_cam)) break;
    solve_jointly(problem, o, &r);
    r.steps += steps;
  }
  hold_scales(priors, o, problem, &r);
}

}  // namespace align_detail

double scale_against_prior(const Eigen::Matrix3d& pano, const SourcePrior& prior) {
  const std::vector<Eigen::Vector2d> pts = align_detail::prior_points(prior);
  const double placed = polygon_area(align_detail::footprint_quad(pano, pts));
  const double telemetry = polygon_area(align_detail::footprint_quad(prior.pano_from_cam, pts));
  return telemetry > 0 ? std::sqrt(placed / telemetry) : 1.0;
}

}  // namespace skystitch
