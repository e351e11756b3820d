#include "skystitch/align/telemetry_consistency.h"

#include <algorithm>
#include <cmath>
#include <queue>
#include <tuple>

#include <Eigen/Dense>

#include "skystitch/geometry/homography.h"

namespace skystitch {

namespace {

constexpr double kPi = 3.14159265358979323846;

std::vector<Eigen::Vector2d> frame_points(int w, int h) {
  const double x = w - 1, y = h - 1;
  return {{0, 0}, {x, 0}, {x, y}, {0, y}, {x / 2, y / 2}};
}

// The pano-to-pano similarity that best maps `from`'s placement of a w x h frame onto `to`'s.
Eigen::Matrix3d similarity_between(const Eigen::Matrix3d& from, const Eigen::Matrix3d& to, int w, int h) {
  std::vector<Eigen::Vector2d> p, q;
  for (const Eigen::Vector2d& x : frame_points(w, h)) {
    p.push_back(apply_homography(from, x));
    q.push_back(apply_homography(to, x));
  }
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  fit_similarity(p, q, &s);
  return s;
}

// Every source of each group of sources with priors joined by measured pairs, placed from the pairs
// alone (a maximum spanning tree by pair weight, from the group's first source at its prior). Each
// pair moves its second source by a similarity of the panorama (its placement through the pair
// against its prior, fitted over its footprint): chained similarities keep a pair's small
// perspective error from growing along the tree, as chained homographies would.
struct Groups {
  std::vector<int> group;  // per source, -1: in no pair
  std::vector<Eigen::Matrix3d>
      root_from_cam;  // the group's placement from its pairs (pano px, gauge of its root)
  int count = 0;
};

Groups place_from_pairs(const std::vector<ConsistencySource>& sources,
                        const std::vector<PairConstraint>& pairs) {
  const int n = static_cast<int>(sources.size());
  Groups g{std::vector<int>(n, -1), std::vector<Eigen::Matrix3d>(n, Eigen::Matrix3d::Identity()), 0};
  std::vector<Eigen::Matrix3d> correction(n, Eigen::Matrix3d::Identity());  // placed = correction * prior
  std::vector<std::vector<int>> adj(n);
  for (size_t k = 0; k < pairs.size(); ++k) {
    const PairConstraint& p = pairs[k];
    if (p.predicted || !sources[p.a].valid || !sources[p.b].valid) continue;
    adj[p.a].push_back(static_cast<int>(k));
    adj[p.b].push_back(static_cast<int>(k));
  }
  for (int root = 0; root < n; ++root) {
    if (g.group[root] >= 0 || adj[root].empty()) continue;
    using Item = std::tuple<double, int, int>;  // weight, node, pair (-1: root)
    std::priority_queue<Item> heap;
    heap.emplace(0.0, root, -1);
    while (!heap.empty()) {
      const auto [weight, u, k] = heap.top();
      heap.pop();
      if (g.group[u] >= 0) continue;
      g.group[u] = g.count;
      if (k >= 0) {
        const PairConstraint& p = pairs[k];
        const int from = u == p.a ? p.b : p.a;
        // u through the pair from `from`'s prior: pano_from_u = pano_from_from * from_from_u.
        const Eigen::Matrix3d from_from_u =
            u == p.a ? Eigen::Matrix3d(p.b_from_a) : Eigen::Matrix3d(p.b_from_a.inverse());
        const ConsistencySource& su = sources[u];
        const Eigen::Matrix3d through = sources[from].prior_pano_from_cam * from_from_u;
        correction[u] =
            correction[from] * similarity_between(su.prior_pano_from_cam, through, su.width, su.height);
      }
      g.root_from_cam[u] = correction[u] * sources[u].prior_pano_from_cam;
      for (int e : adj[u]) {
        const int other = pairs[e].a == u ? pairs[e].b : pairs[e].a;
        if (g.group[other] < 0) heap.emplace(pairs[e].weight, other, e);
      }
    }
    ++g.count;
  }
  return g;
}

struct Fit {
  Eigen::Matrix3d pano_from_root = Eigen::Matrix3d::Identity();
  std::vector<Disagreement> d;  // per member
  int inliers = 0;
  double sum_sigmas = 0.0;
};

Fit evaluate(const Eigen::Matrix3d& pano_from_root, const std::vector<int>& members,
             const std::vector<ConsistencySource>& sources, const Groups& g, const ConsistencyOptions& o) {
  Fit f;
  f.pano_from_root = pano_from_root;
  for (int s : members) {
    const ConsistencySource& c = sources[s];
    f.d.push_back(placement_disagreement(pano_from_root * g.root_from_cam[s], c.prior_pano_from_cam, c.width,
                                         c.height, c.position_sigma_px, o.rotation_sigma_deg, o.scale_sigma));
    if (f.d.back().sigmas <= o.max_sigmas) ++f.inliers, f.sum_sigmas += f.d.back().sigmas;
  }
  return f;
}

// The similarity from the group's pair placement onto the priors of `fitted` (member positions).
bool fit_members(const std::vector<int>& members, const std::vector<char>& fitted,
                 const std::vector<ConsistencySource>& sources, const Groups& g,
                 Eigen::Matrix3d* pano_from_root) {
  std::vector<Eigen::Vector2d> from, to;
  for (size_t m = 0; m < members.size(); ++m) {
    if (!fitted[m]) continue;
    const ConsistencySource& c = sources[members[m]];
    for (const Eigen::Vector2d& x : frame_points(c.width, c.height)) {
      from.push_back(apply_homography(g.root_from_cam[members[m]], x));
      to.push_back(apply_homography(c.prior_pano_from_cam, x));
    }
  }
  return fit_similarity(from, to, pano_from_root);
}

}  // namespace

Disagreement placement_disagreement(const Eigen::Matrix3d& placed, const Eigen::Matrix3d& prior, int width,
                                    int height, double position_sigma_px, double rotation_sigma_deg,
                                    double scale_sigma) {
  Disagreement d;
  const Eigen::Vector2d c((width - 1) / 2.0, (height - 1) / 2.0);
  const double r = std::max(1.0, std::min(width, height) / 4.0);
  const Eigen::Vector2d pc = apply_homography(placed, c), qc = apply_homography(prior, c);
  d.position_px = (pc - qc).norm();
  // The turn of both image axes together (summed before the angle: two axes each turned by about
  // 180 degrees must not average +180 and -180 to 0).
  double cross = 0, dot = 0, log_scale = 0;
  for (const Eigen::Vector2d& axis : {Eigen::Vector2d(r, 0), Eigen::Vector2d(0, r)}) {
    const Eigen::Vector2d u = apply_homography(placed, c + axis) - pc,
                          v = apply_homography(prior, c + axis) - qc;
    cross += v.x() * u.y() - v.y() * u.x();
    dot += v.dot(u);
    log_scale += std::log(u.norm() / v.norm()) / 2;
  }
  d.rotation_deg = std::atan2(cross, dot) * 180.0 / kPi;
  d.scale = std::exp(log_scale);
  d.sigmas = std::max({d.position_px / position_sigma_px, std::abs(d.rotation_deg) / rotation_sigma_deg,
                       std::abs(log_scale) / scale_sigma});
  if (!std::isfinite(d.sigmas)) d.sigmas = 1e300;
  d.checked = true;
  return d;
}

std::vector<Disagreement> check_sources(const std::vector<ConsistencySource>& sources,
                                        const std::vector<PairConstraint>& pairs,
                                        const ConsistencyOptions& o) {
  o.check().throw_if_invalid("check_sources");
  const int n = static_cast<int>(sources.size());
  std::vector<Disagreement> out(n);
  const Groups g = place_from_pairs(sources, pairs);
  for (int group = 0; group < g.count; ++group) {
    std::vector<int> members;  // with a prior
    for (int s = 0; s < n; ++s)
      if (g.group[s] == group && sources[s].valid) members.push_back(s);
    if (static_cast<int>(members.size()) < o.min_sources) continue;
    // Each member's prior alone fixes a gauge; the one most members agree with wins, refitted on them.
    Fit best;
    best.inliers = -1;
    for (size_t m = 0; m < members.size(); ++m) {
      std::vector<char> only(members.size(), 0);
      only[m] = 1;
      Eigen::Matrix3d h;
      if (!fit_members(members, only, sources, g, &h)) continue;
      Fit f = evaluate(h, members, sources, g, o);
      if (f.inliers > best.inliers || (f.inliers == best.inliers && f.sum_sigmas < best.sum_sigmas))
        best = std::move(f);
    }
    for (int round = 0; round < 2 && 2 * best.inliers > static_cast<int>(members.size()); ++round) {
      std::vector<char> agree(members.size());
      for (size_t m = 0; m < members.size(); ++m) agree[m] = best.d[m].sigmas <= o.max_sigmas;
      Eigen::Matrix3d h;
      if (!fit_members(members, agree, sources, g, &h)) break;
      best = evaluate(h, members, sources, g, o);
    }
    // No consistent majority: the images cannot say whose telemetry is wrong.
    if (2 * best.inliers <= static_cast<int>(members.size())) continue;
    for (size_t m = 0; m < members.size(); ++m) {
      out[members[m]] = best.d[m];
      out[members[m]].placed_pano_from_cam =
          normalize_homography(best.pano_from_root * g.root_from_cam[members[m]]);
      out[members[m]].flagged = best.d[m].sigmas > o.max_sigmas;
    }
  }
  return out;
}

Disagreement check_pair(const ConsistencySource& a, const ConsistencySource& b,
                        const Eigen::Matrix3d& b_from_a, const ConsistencyOptions& o) {
  const double root2 = std::sqrt(2.0);
  return placement_disagreement(normalize_homography(a.prior_pano_from_cam * b_from_a.inverse()),
                                b.prior_pano_from_cam, b.width, b.height,
                                std::hypot(a.position_sigma_px, b.position_sigma_px),
                                root2 * o.rotation_sigma_deg, root2 * o.scale_sigma);
}

}  // namespace skystitch
