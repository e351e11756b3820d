// Seams that avoid high-parallax areas (issue 15): where a frame comes down on map already drawn,
// the two are cut apart along a seam through where they agree, instead of averaged. Over relief the
// map's heights are never exact, and where they err the overlapping frames disagree (each shows the
// ground displaced along its own ray): a mean shows both, a cut through there shows a break. The
// seam is found by dynamic programming (OpenCV's DpSeamFinder, colour and gradient cost: seven
// times faster here than its graph cut) over the overlap, shrunk to a bounded size, and the frame's
// side is feathered in across it.
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

namespace skystitch {

struct SeamCutOptions {
  int feather_px = 6;                   // cross-fade either side of the seam (map px)
  double max_megapixels = 0.1;          // the overlap is shrunk to at most this for the cut
  double max_region_megapixels = 16.0;  // a larger footprint is averaged in instead (TileMap)
};

// What the seams of the frames cut in so far passed through: the mean difference between a frame
// and the map under it (grey levels, 0-255) over all their overlaps and along the seams alone, both
// clear of the frames' own feathered borders (where the cut had no choice).
struct SeamCutStats {
  int64_t cuts = 0;  // frames cut in over map already drawn
  double overlap_difference_sum = 0.0, seam_difference_sum = 0.0;
  int64_t overlap_px = 0, seam_px = 0;
  double overlap_difference() const { return overlap_px > 0 ? overlap_difference_sum / overlap_px : 0.0; }
  double seam_difference() const { return seam_px > 0 ? seam_difference_sum / seam_px : 0.0; }
};

// The share of the new frame in each pixel (CV_32F, 0-1) over a region: 1 where only it has pixels
// (new_weight > 0, old_weight 0), 0 where it has none, and across the overlap its side of the seam,
// faded over feather_px and never above its own feather (new_weight / 255). Colours CV_8UC3 and
// weights CV_8UC1 of one size.
cv::Mat seam_cut_share(const cv::Mat& old_colour, const cv::Mat& old_weight, const cv::Mat& new_colour,
                       const cv::Mat& new_weight, const SeamCutOptions& options, SeamCutStats* stats);

}  // namespace skystitch
