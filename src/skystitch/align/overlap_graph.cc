#include "skystitch/align/overlap_graph.h"

#include <algorithm>
#include <cmath>
#include <map>

namespace skystitch {

Polygon footprint_polygon(const SourceFootprint& s) {
  if (!s.valid || s.width <= 0 || s.height <= 0) return {};
  return transform_polygon(s.pano_from_cam, rectangle(-0.5, -0.5, s.width - 0.5, s.height - 0.5));
}

Polygon grow_polygon(const Polygon& p, double margin) {
  if (p.empty() || margin <= 0) return p;
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& q : p) c += q;
  c /= static_cast<double>(p.size());
  Polygon out;
  out.reserve(p.size());
  for (const Eigen::Vector2d& q : p) {
    const Eigen::Vector2d d = q - c;
    const double n = d.norm();
    // sqrt(2): a rectangle's corner moves out diagonally, so each side moves by about `margin`.
    out.push_back(n > 1e-12 ? Eigen::Vector2d(q + d / n * margin * std::sqrt(2.0)) : q);
  }
  return out;
}

std::vector<CandidatePair> candidate_pairs(const std::vector<SourceFootprint>& sources, double min_overlap,
                                           double margin_px) {
  std::vector<Polygon> polys(sources.size());
  std::vector<double> areas(sources.size(), 0.0);
  for (size_t i = 0; i < sources.size(); ++i) {
    polys[i] = grow_polygon(footprint_polygon(sources[i]), margin_px);
    areas[i] = polygon_area(polys[i]);
  }
  std::vector<CandidatePair> out;
  for (size_t a = 0; a < sources.size(); ++a) {
    for (size_t b = a + 1; b < sources.size(); ++b) {
      if (areas[a] <= 0 || areas[b] <= 0) continue;
      const double shared = polygon_area(clip_convex(polys[a], polys[b]));
      const double overlap = shared / std::min(areas[a], areas[b]);
      if (overlap >= min_overlap) out.push_back({static_cast<int>(a), static_cast<int>(b), overlap});
    }
  }
  return out;
}

std::vector<CandidatePair> strongest_pairs(std::vector<CandidatePair> pairs, int per_source) {
  if (per_source <= 0) return pairs;
  std::vector<size_t> order(pairs.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t x, size_t y) { return pairs[x].overlap > pairs[y].overlap; });
  std::map<int, int> degree;
  std::vector<char> keep(pairs.size(), 0);
  for (size_t i : order) {
    const CandidatePair& p = pairs[i];
    if (degree[p.a] < per_source || degree[p.b] < per_source) {
      keep[i] = 1;
      ++degree[p.a];
      ++degree[p.b];
    }
  }
  std::vector<CandidatePair> out;
  for (size_t i = 0; i < pairs.size(); ++i)
    if (keep[i]) out.push_back(pairs[i]);
  return out;
}

}  // namespace skystitch
