#include "skystitch/align/overlap_graph.h"

#include <algorithm>

namespace skystitch {

Polygon footprint_polygon(const SourceFootprint& s) {
  if (!s.valid || s.width <= 0 || s.height <= 0) return {};
  return transform_polygon(s.pano_from_cam, rectangle(-0.5, -0.5, s.width - 0.5, s.height - 0.5));
}

std::vector<CandidatePair> candidate_pairs(const std::vector<SourceFootprint>& sources, double min_overlap) {
  std::vector<Polygon> polys(sources.size());
  std::vector<double> areas(sources.size(), 0.0);
  for (size_t i = 0; i < sources.size(); ++i) {
    polys[i] = footprint_polygon(sources[i]);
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

}  // namespace skystitch
