#include "skystitch/align/global_alignment.h"

#include <algorithm>
#include <cmath>
#include <queue>
#include <stdexcept>

#include <Eigen/Dense>

#include "skystitch/align/joint_solve.h"
#include "skystitch/geometry/homography.h"

namespace skystitch {

namespace align_detail {

std::vector<Eigen::Vector2d> prior_points(const SourcePrior& p) {
  const double w = p.width - 1, h = p.height - 1;
  return {{0, 0}, {w, 0}, {w, h}, {0, h}, {w / 2, h / 2}};
}

}  // namespace align_detail

using align_detail::prior_points;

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

Eigen::Vector2d pair_partner(const PairConstraint& c, size_t k) {
  return c.points_b.empty() ? apply_homography(c.b_from_a, c.points_a[k]) : c.points_b[k];
}

double pair_disagreement_px(const std::vector<Eigen::Matrix3d>& pano, const std::vector<SourceState>& state,
                            const std::vector<PairConstraint>& pairs) {
  double sum = 0;
  size_t n = 0;
  for (const PairConstraint& p : pairs) {
    if (state[p.a] == SourceState::kMissing || state[p.b] == SourceState::kMissing) continue;
    for (size_t k = 0; k < p.points_a.size(); ++k) {
      const Eigen::Vector2d via_a = apply_homography(pano[p.a], p.points_a[k]);
      const Eigen::Vector2d via_b = apply_homography(pano[p.b], pair_partner(p, k));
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
    align_detail::solve_joint(priors, pairs, o, &r);
  }
  r.pair_rms_px = pair_disagreement_px(r.pano_from_cam, r.state, pairs);
  return r;
}

}  // namespace skystitch
