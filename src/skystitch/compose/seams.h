// Seams between the sources of a frame set: Voronoi cells of their frame centres in panorama space
// (each canvas pixel belongs to the covering source whose frame centre is nearest), as a label image
// for the multi-band blender, and as the analytic geometry the tiled renderer works with (a cell's
// bisectors are straight lines, so a tile's distances are bounded by its corners).
#pragma once

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/compose/placement.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch::compose_detail {

inline constexpr uint8_t kNoLabel = 255;  // a canvas pixel no source covers

// One source for voronoi_labels(): where its warped frame lies and which of those pixels it covers.
struct SeamSource {
  bool valid = false;
  cv::Rect roi;                  // in the canvas
  const cv::Mat* mask = nullptr; // CV_8U, roi-sized, non-zero where the frame has data
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // frame centre in the canvas
};

// Per canvas pixel (CV_8U, canvas-sized), the index of the covering source whose centre is nearest,
// kNoLabel where none covers it. At most 254 sources.
cv::Mat voronoi_labels(int width, int height, const std::vector<SeamSource>& sources, ThreadPool* pool);

// The geometry of one frame set on the canvas: where a canvas point falls in each source, the
// Voronoi distances, and whether one source owns a region outright.
class VoronoiGeometry {
 public:
  VoronoiGeometry(const std::vector<Placement>& ps, double feather) : ps_(ps), feather_(feather) {}

  // Where canvas point (x, y) falls in source s: false when outside its frame; *border the distance
  // to the frame's edge (px of the frame).
  bool map(int s, double x, double y, double* u, double* v, double* border) const {
    const Eigen::Matrix3d& h = ps_[s].cam_from_pano;
    const double z = h(2, 0) * x + h(2, 1) * y + h(2, 2);
    if (!(z > 1e-12)) return false;
    *u = (h(0, 0) * x + h(0, 1) * y + h(0, 2)) / z;
    *v = (h(1, 0) * x + h(1, 1) * y + h(1, 2)) / z;
    const int wmax = ps_[s].image->cols - 1, hmax = ps_[s].image->rows - 1;
    if (!(*u >= 0 && *v >= 0 && *u <= wmax && *v <= hmax)) return false;
    *border = std::min(std::min(*u, *v), std::min(wmax - *u, hmax - *v));
    return true;
  }
  // Source s covers the four corners of r, at least `margin` inside its frame.
  bool covers(int s, const cv::Rect& r, double margin) const {
    for (int c = 0; c < 4; ++c) {
      double u, v, b;
      if (!map(s, corner_x(r, c), corner_y(r, c), &u, &v, &b) || b < margin) return false;
    }
    return true;
  }
  double d2(int s, double x, double y) const { return (Eigen::Vector2d(x, y) - ps_[s].centre).squaredNorm(); }
  // Signed distance of (x, y) from the bisector of s and t, positive on t's side (nearer t).
  double beyond(int s, int t, double x, double y) const {
    const double gap = (ps_[s].centre - ps_[t].centre).norm();
    return gap > 1e-9 ? (d2(s, x, y) - d2(t, x, y)) / (2 * gap) : 0.0;
  }
  // The source that owns all of `r`, or -1: it covers every corner (with `feather` to spare from
  // its border) and lies more than `feather` inside its cell from every other candidate's at every
  // corner (the frame minus its border band is convex, and bisector distances are affine).
  int owner_of(const cv::Rect& r, const std::vector<int>& among) const {
    int who = -1;
    double best = std::numeric_limits<double>::infinity();
    for (int s : among) {
      double u, v, b;
      if (map(s, r.x, r.y, &u, &v, &b) && d2(s, r.x, r.y) < best) best = d2(s, r.x, r.y), who = s;
    }
    if (who < 0 || !covers(who, r, feather_)) return -1;
    for (int c = 0; c < 4; ++c)
      for (int t : among)
        if (t != who && !(beyond(t, who, corner_x(r, c), corner_y(r, c)) > std::max(feather_, 0.5))) return -1;
    return who;
  }
  // Candidates that cannot reach `r` dropped: when a source L covers the whole region (its border
  // ramp does not matter: it only lowers weights), the nearest covering centre is never farther
  // than L's, so a source t whose bisector with L lies beyond feather * (its largest centre gap /
  // its gap to L) at every corner has no weight there. L is the covering source nearest the
  // region's centre, which culls the most.
  std::vector<int> reaching(const cv::Rect& r, const std::vector<int>& cand) const {
    const double cx = r.x + (r.width - 1) / 2.0, cy = r.y + (r.height - 1) / 2.0;
    int cover = -1;
    for (int s : cand)
      if (covers(s, r, 0.0) && (cover < 0 || d2(s, cx, cy) < d2(cover, cx, cy))) cover = s;
    if (cover < 0) return cand;
    std::vector<int> kept;
    for (int t : cand) {
      if (t == cover) {
        kept.push_back(t);
        continue;
      }
      double widest = 0;
      for (int q : cand) widest = std::max(widest, (ps_[t].centre - ps_[q].centre).norm());
      const double gap = std::max(1e-9, (ps_[t].centre - ps_[cover].centre).norm());
      bool far = true;
      for (int c = 0; c < 4 && far; ++c)
        far = beyond(t, cover, corner_x(r, c), corner_y(r, c)) > feather_ * widest / gap;
      if (!far) kept.push_back(t);
    }
    return kept;
  }

  static double corner_x(const cv::Rect& r, int c) { return (c & 1) ? r.x + r.width - 1 : r.x; }
  static double corner_y(const cv::Rect& r, int c) { return (c & 2) ? r.y + r.height - 1 : r.y; }

 private:
  const std::vector<Placement>& ps_;
  double feather_;
};

}  // namespace skystitch::compose_detail
