#include "skystitch/align/global_alignment.h"

#include <algorithm>
#include <cmath>
#include <queue>
#include <stdexcept>

#include <Eigen/Dense>

#include "skystitch/geometry/homography.h"

namespace skystitch {

namespace {

struct Edge {
  int pair;   // index into pairs
  int other;  // the neighbour
};

// cam_to_from_cam_from for the pair constraint seen from `from`.
Eigen::Matrix3d neighbour_from(const PairConstraint& p, int from) {
  return from == p.a ? Eigen::Matrix3d(p.b_from_a) : Eigen::Matrix3d(p.b_from_a.inverse());
}

// Where a source is placed before any pair says otherwise: its temporal prior when it has one (the
// previous alignment, advanced), else its telemetry prior.
bool anchored(const SourcePrior& p) { return p.valid || p.temporal_valid; }
const Eigen::Matrix3d& anchor(const SourcePrior& p) { return p.temporal_valid ? p.temporal_pano_from_cam : p.pano_from_cam; }

// Spanning-tree placement; fills pano, state, parent edge; returns the per-source tree depth order.
struct Tree {
  std::vector<int> parent, parent_pair, depth, component;
};

Tree chain(const std::vector<SourcePrior>& priors, const std::vector<PairConstraint>& pairs,
           const std::vector<std::vector<Edge>>& adj, std::vector<Eigen::Matrix3d>* pano,
           std::vector<SourceState>* state) {
  const int n = static_cast<int>(priors.size());
  Tree t{std::vector<int>(n, -1), std::vector<int>(n, -1), std::vector<int>(n, -1), std::vector<int>(n, -1)};
  std::vector<int>& component = t.component;
  // Components of the accepted-pair graph.
  int comps = 0;
  for (int s = 0; s < n; ++s) {
    if (component[s] >= 0) continue;
    std::vector<int> stack{s};
    component[s] = comps;
    while (!stack.empty()) {
      const int u = stack.back();
      stack.pop_back();
      for (const Edge& e : adj[u]) {
        if (component[e.other] < 0) {
          component[e.other] = comps;
          stack.push_back(e.other);
        }
      }
    }
    ++comps;
  }
  for (int c = 0; c < comps; ++c) {
    // Root: the source with a prior and the most pair weight.
    int root = -1;
    double best = -1;
    for (int s = 0; s < n; ++s) {
      if (component[s] != c || !anchored(priors[s])) continue;
      double w = 0;
      for (const Edge& e : adj[s]) w += pairs[e.pair].weight;
      if (w > best) best = w, root = s;
    }
    if (root < 0) continue;  // no source of this component knows where it is: all missing
    // Prim: maximum spanning tree by pair weight.
    using Item = std::tuple<double, int, int, int>;  // weight, node, parent, pair
    std::priority_queue<Item> heap;
    heap.emplace(0.0, root, -1, -1);
    while (!heap.empty()) {
      auto [w, u, par, pr] = heap.top();
      heap.pop();
      if (t.depth[u] >= 0) continue;
      if (par < 0) {
        (*pano)[u] = anchor(priors[u]);
        t.depth[u] = 0;
      } else {
        // pano_from_cam_u = pano_from_cam_par * cam_par_from_cam_u
        (*pano)[u] = normalize_homography((*pano)[par] * neighbour_from(pairs[pr], u));
        t.depth[u] = t.depth[par] + 1;
      }
      t.parent[u] = par;
      t.parent_pair[u] = pr;
      bool measured = false;
      for (const Edge& e : adj[u]) measured = measured || !pairs[e.pair].predicted;
      (*state)[u] = measured ? SourceState::kStitched
                    : (!adj[u].empty() || priors[u].temporal_valid) ? SourceState::kPredicted
                                                                     : SourceState::kPrior;
      for (const Edge& e : adj[u])
        if (t.depth[e.other] < 0) heap.emplace(pairs[e.pair].weight, e.other, u, e.pair);
    }
  }
  return t;
}

Eigen::Matrix<double, 2, 8> jacobian(const Eigen::Matrix3d& h, const Eigen::Vector2d& p, Eigen::Vector2d* value) {
  const double x = p.x(), y = p.y();
  const Eigen::Vector3d q = h * Eigen::Vector3d(x, y, 1);
  const double w = 1.0 / q.z();
  const double u = q.x() * w, v = q.y() * w;
  *value = Eigen::Vector2d(u, v);
  Eigen::Matrix<double, 2, 8> j;
  j << x * w, y * w, w, 0, 0, 0, -u * x * w, -u * y * w, 0, 0, 0, x * w, y * w, w, -v * x * w, -v * y * w;
  return j;
}

std::vector<Eigen::Vector2d> prior_points(const SourcePrior& p) {
  const double w = p.width - 1, h = p.height - 1;
  return {{0, 0}, {w, 0}, {w, h}, {0, h}, {w / 2, h / 2}};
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
  for (size_t k = 0; k + 1 < pts.size(); ++k) radius += (apply_homography(p.pano_from_cam, pts[k]) - pc).norm();
  radius = std::max(1.0, radius / static_cast<double>(pts.size() - 1));
  std::vector<PriorTerm> terms{{centre, centre, false, 1.0 / (p.sigma_px > 0 ? p.sigma_px : o.prior_sigma_px)}};
  for (size_t k = 0; k + 1 < pts.size(); ++k) terms.push_back({pts[k], centre, true, 1.0 / (o.prior_shape_sigma * radius)});
  return terms;
}

Eigen::Vector2d prior_residual(const Eigen::Matrix3d& pano, const SourcePrior& p, const PriorTerm& t) {
  Eigen::Vector2d r = apply_homography(pano, t.point) - apply_homography(p.pano_from_cam, t.point);
  if (t.relative) r -= apply_homography(pano, t.centre) - apply_homography(p.pano_from_cam, t.centre);
  return r;
}

// The chain places a component where its root's prior says; the priors of all its sources say
// better (their temporal priors where they have them). Moves each component by the similarity (scale, rotation, shift) that best maps its
// placement onto its priors, which keeps its pairs exactly as consistent as they were. Without it
// the whole formation jumps between frames by its root's GPS error whenever the root changes.
void fit_gauge(const std::vector<SourcePrior>& priors, const Tree& tree, std::vector<Eigen::Matrix3d>* pano,
               const std::vector<SourceState>& state) {
  const int n = static_cast<int>(priors.size());
  int comps = 0;
  for (int c : tree.component) comps = std::max(comps, c + 1);
  for (int c = 0; c < comps; ++c) {
    std::vector<Eigen::Vector2d> from, to;
    for (int s = 0; s < n; ++s) {
      if (tree.component[s] != c || state[s] == SourceState::kMissing || !anchored(priors[s])) continue;
      for (const Eigen::Vector2d& x : prior_points(priors[s])) {
        from.push_back(apply_homography((*pano)[s], x));
        to.push_back(apply_homography(anchor(priors[s]), x));
      }
    }
    Eigen::Matrix3d g;
    if (!fit_similarity(from, to, &g) || std::abs(std::hypot(g(0, 0), g(1, 0)) - 1.0) > 0.5) continue;
    for (int s = 0; s < n; ++s)
      if (tree.component[s] == c && state[s] != SourceState::kMissing) (*pano)[s] = normalize_homography(g * (*pano)[s]);
  }
}

}  // namespace

Eigen::Matrix3d fractional_correction(const Eigen::Matrix3d& correction, double f) {
  const Eigen::Matrix3d e = normalize_homography(correction);
  const Eigen::Matrix2d a = e.block<2, 2>(0, 0);
  const double theta = std::atan2(a(1, 0), a(0, 0));
  const Eigen::Matrix2d rot = Eigen::Rotation2Dd(theta).toRotationMatrix();
  const Eigen::Matrix2d upper = rot.transpose() * a;  // A = R(theta) * U, U upper triangular
  const Eigen::Matrix2d uf = Eigen::Matrix2d::Identity() + f * (upper - Eigen::Matrix2d::Identity());
  Eigen::Matrix3d out = Eigen::Matrix3d::Identity();
  out.block<2, 2>(0, 0) = Eigen::Rotation2Dd(f * theta).toRotationMatrix() * uf;
  out(0, 2) = f * e(0, 2);
  out(1, 2) = f * e(1, 2);
  out(2, 0) = f * e(2, 0);
  out(2, 1) = f * e(2, 1);
  return out;
}

double pair_disagreement_px(const std::vector<Eigen::Matrix3d>& pano, const std::vector<SourceState>& state,
                            const std::vector<PairConstraint>& pairs) {
  double sum = 0;
  size_t n = 0;
  for (const PairConstraint& p : pairs) {
    if (state[p.a] == SourceState::kMissing || state[p.b] == SourceState::kMissing) continue;
    for (const Eigen::Vector2d& x : p.points_a) {
      const Eigen::Vector2d via_a = apply_homography(pano[p.a], x);
      const Eigen::Vector2d via_b = apply_homography(pano[p.b], apply_homography(p.b_from_a, x));
      sum += (via_a - via_b).squaredNorm();
      ++n;
    }
  }
  return n > 0 ? std::sqrt(sum / n) : 0.0;
}

namespace {

// Loop closing (SkyStitch): every accepted pair that is not a tree edge, strongest first, closes a
// loop whose error is split evenly along the loop's tree path.
void close_loops(const std::vector<PairConstraint>& pairs, const Tree& tree, AlignReport* r) {
  std::vector<int> loops;
  for (size_t k = 0; k < pairs.size(); ++k) {
    const PairConstraint& p = pairs[k];
    if (r->state[p.a] == SourceState::kMissing || r->state[p.b] == SourceState::kMissing) continue;
    if (tree.parent_pair[p.a] == static_cast<int>(k) || tree.parent_pair[p.b] == static_cast<int>(k)) continue;
    loops.push_back(static_cast<int>(k));
  }
  std::sort(loops.begin(), loops.end(), [&](int x, int y) { return pairs[x].weight > pairs[y].weight; });
  for (int k : loops) {
    const PairConstraint& p = pairs[k];
    // Tree path a -> ... -> b through their lowest common ancestor.
    std::vector<int> up_a{p.a}, up_b{p.b};
    int u = p.a, v = p.b;
    while (u != v) {
      if (tree.depth[u] >= tree.depth[v]) {
        u = tree.parent[u];
        up_a.push_back(u);
      } else {
        v = tree.parent[v];
        up_b.push_back(v);
      }
    }
    std::vector<int> path = up_a;  // a .. lca
    for (int q = static_cast<int>(up_b.size()) - 2; q >= 0; --q) path.push_back(up_b[q]);  // .. b
    const int len = static_cast<int>(path.size()) - 1;
    if (len < 1) continue;
    // E maps a's panorama placement to where the b-side chain puts it; should be the identity.
    const Eigen::Matrix3d e = normalize_homography(r->pano_from_cam[p.b] * p.b_from_a * r->pano_from_cam[p.a].inverse());
    for (int q = 1; q <= len; ++q) {
      const int node = path[q];
      const Eigen::Matrix3d c = fractional_correction(e, static_cast<double>(q) / len).inverse();
      r->pano_from_cam[node] = normalize_homography(c * r->pano_from_cam[node]);
    }
    ++r->loops_closed;
  }
}

// The joint least squares over the placed sources' homographies (8 parameters each): pairs,
// temporal priors and telemetry priors, as a cost and its normal equations.
class JointProblem {
 public:
  JointProblem(const std::vector<SourcePrior>& priors, const std::vector<PairConstraint>& pairs,
               const std::vector<SourceState>& state, const AlignOptions& o)
      : priors_(priors), pairs_(pairs), o_(o), var_(priors.size(), -1), wp_(1.0 / o.pair_sigma_px),
        wt_(1.0 / o.temporal_sigma_px) {
    for (size_t s = 0; s < priors.size(); ++s)
      if (state[s] != SourceState::kMissing) var_[s] = nv_++;
  }
  int variables() const { return nv_; }

  double cost(const std::vector<Eigen::Matrix3d>& pano) const {
    double c = 0;
    for (const PairConstraint& p : pairs_) {
      if (var_[p.a] < 0 || var_[p.b] < 0) continue;
      const double w2 = p.weight * pair_w2(p);
      for (const Eigen::Vector2d& x : p.points_a) {
        const Eigen::Vector2d d = apply_homography(pano[p.a], x) - apply_homography(pano[p.b], apply_homography(p.b_from_a, x));
        c += w2 * d.squaredNorm();
      }
    }
    for (size_t s = 0; s < priors_.size(); ++s) {
      if (var_[s] < 0) continue;
      if (priors_[s].valid)
        for (const PriorTerm& t : prior_terms(priors_[s], o_))
          c += t.weight * t.weight * prior_residual(pano[s], priors_[s], t).squaredNorm();
      if (priors_[s].temporal_valid)
        for (const Eigen::Vector2d& x : prior_points(priors_[s]))
          c += wt_ * wt_ * (apply_homography(pano[s], x) - apply_homography(priors_[s].temporal_pano_from_cam, x)).squaredNorm();
    }
    return c;
  }

  void normal_equations(const std::vector<Eigen::Matrix3d>& pano, Eigen::MatrixXd* jtj, Eigen::VectorXd* jtr) const {
    *jtj = Eigen::MatrixXd::Zero(8 * nv_, 8 * nv_);
    *jtr = Eigen::VectorXd::Zero(8 * nv_);
    add_pairs(pano, jtj, jtr);
    add_temporal_priors(pano, jtj, jtr);
    add_telemetry_priors(pano, jtj, jtr);
  }

  // `delta` applied to every placed source's 8 parameters.
  std::vector<Eigen::Matrix3d> moved(const std::vector<Eigen::Matrix3d>& pano, const Eigen::VectorXd& delta) const {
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
  // panorama pixels (the Brighton survey ends at 0.42-0.73 of its telemetry's footprint area).
  double pair_w2(const PairConstraint& p) const {
    const double w = p.sigma_px > o_.pair_sigma_px ? 1.0 / p.sigma_px : wp_;
    return w * w;
  }
  void add_pairs(const std::vector<Eigen::Matrix3d>& pano, Eigen::MatrixXd* jtj, Eigen::VectorXd* jtr) const {
    for (const PairConstraint& p : pairs_) {
      const int va = var_[p.a], vb = var_[p.b];
      if (va < 0 || vb < 0) continue;
      const double w2 = p.weight * pair_w2(p);
      for (const Eigen::Vector2d& x : p.points_a) {
        Eigen::Vector2d ua, ub;
        const Eigen::Matrix<double, 2, 8> ja = jacobian(pano[p.a], x, &ua);
        const Eigen::Matrix<double, 2, 8> jb = -jacobian(pano[p.b], apply_homography(p.b_from_a, x), &ub);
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
  void add_temporal_priors(const std::vector<Eigen::Matrix3d>& pano, Eigen::MatrixXd* jtj, Eigen::VectorXd* jtr) const {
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
  void add_telemetry_priors(const std::vector<Eigen::Matrix3d>& pano, Eigen::MatrixXd* jtj, Eigen::VectorXd* jtr) const {
    for (size_t s = 0; s < priors_.size(); ++s) {
      const int v = var_[s];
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
};

// Levenberg-Marquardt from the spanning-tree chain: the common (gauge) motion of the formation is
// only weakly held by the priors and is curved in these parameters, so plain Gauss-Newton
// overshoots along it.
void solve_jointly(const JointProblem& problem, const AlignOptions& o, AlignReport* r) {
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

}  // namespace

AlignReport align_sources(const std::vector<SourcePrior>& priors, const std::vector<PairConstraint>& pairs,
                          const AlignOptions& o) {
  o.check().throw_if_invalid("align_sources");
  const int n = static_cast<int>(priors.size());
  AlignReport r;
  r.pano_from_cam.assign(n, Eigen::Matrix3d::Identity());
  r.state.assign(n, SourceState::kMissing);
  std::vector<std::vector<Edge>> adj(n);
  for (size_t k = 0; k < pairs.size(); ++k) {
    const PairConstraint& p = pairs[k];
    if (p.a < 0 || p.b < 0 || p.a >= n || p.b >= n || p.a == p.b) throw std::invalid_argument("align_sources: bad pair");
    adj[p.a].push_back({static_cast<int>(k), p.b});
    adj[p.b].push_back({static_cast<int>(k), p.a});
  }
  const Tree tree = chain(priors, pairs, adj, &r.pano_from_cam, &r.state);
  fit_gauge(priors, tree, &r.pano_from_cam, r.state);
  if (o.method == AlignMethod::kLoopClosing) {
    close_loops(pairs, tree, &r);
    fit_gauge(priors, tree, &r.pano_from_cam, r.state);
  } else {
    const JointProblem problem(priors, pairs, r.state, o);
    // The chain composes homographies, so on pairs that disagree with each other (a real lens, trees)
    // it can start far from the solution (footprints shrunk or bent along the tree); where the
    // telemetry places every source at a lower cost, the solve starts there instead.
    std::vector<Eigen::Matrix3d> from_priors = r.pano_from_cam;
    for (int s = 0; s < n; ++s)
      if (r.state[s] != SourceState::kMissing && (priors[s].valid || priors[s].start_only))
        from_priors[s] = priors[s].pano_from_cam;
    if (problem.cost(from_priors) < problem.cost(r.pano_from_cam)) r.pano_from_cam = std::move(from_priors);
    solve_jointly(problem, o, &r);
  }
  r.pair_rms_px = pair_disagreement_px(r.pano_from_cam, r.state, pairs);
  return r;
}

}  // namespace skystitch
