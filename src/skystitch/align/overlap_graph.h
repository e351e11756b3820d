// Candidate pairs of a frame set: the sources whose predicted footprints overlap, from the
// telemetry priors, instead of all N^2 pairs.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "skystitch/geometry/polygon.h"

namespace skystitch {

struct SourceFootprint {
  bool valid = false;
  Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();  // the prior
  int width = 0;                                                // image size, pixels
  int height = 0;
};

struct CandidatePair {
  int a = 0;  // a < b, indices into the sources
  int b = 0;
  double overlap = 0.0;  // predicted shared area / the smaller footprint's area
};

// The image rectangle of a footprint in panorama pixels (empty when part of it is beyond the horizon).
Polygon footprint_polygon(const SourceFootprint& source);

// Pairs whose predicted overlap is at least `min_overlap`, in order of (a, b). `margin_px` grows
// every footprint outward by that much first (the priors' expected error, in panorama pixels), so
// that neighbours the priors place too far apart are still tried; `overlap` is then measured on the
// grown footprints.
std::vector<CandidatePair> candidate_pairs(const std::vector<SourceFootprint>& sources, double min_overlap,
                                           double margin_px = 0.0);

// The strongest pairs only: in order of decreasing overlap, a pair is kept while either of its two
// sources has fewer than `per_source` kept pairs. Every source keeps its `per_source` best
// neighbours (or all it has), so the count grows linearly with the sources (at most per_source x N)
// instead of with their square, and a formation stays connected through its strongest overlaps.
// Order (a, b) is kept. per_source <= 0: all pairs.
std::vector<CandidatePair> strongest_pairs(std::vector<CandidatePair> pairs, int per_source);

// A convex polygon moved outward by `margin` along each vertex's direction from the centroid.
Polygon grow_polygon(const Polygon& convex, double margin);

}  // namespace skystitch
