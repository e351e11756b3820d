// The north-up panorama canvas: u = (E - E0) / gsd, v = (N0 - N) / gsd (conventions.h).
#pragma once

#include <vector>

#include <Eigen/Core>

#include "skystitch/geometry/polygon.h"
#include "skystitch/util/options.h"

namespace skystitch {

struct Canvas {
  double e0_m = 0.0;   // east of the canvas's pixel (0, 0) centre, ENU metres
  double n0_m = 0.0;   // north of it
  double gsd_m = 0.05; // metres per panorama pixel
  int width = 0;
  int height = 0;
  Eigen::Matrix3d pano_from_ground() const;
  Eigen::Matrix3d ground_from_pano() const;
  bool check() const { return gsd_m > 0 && width > 0 && height > 0; }
};

struct CanvasOptions {
  double gsd_m = 0.0;        // metres per pixel; 0: the sources' median ground resolution
  double margin_m = 2.0;     // ground added on every side of the formation's footprints
  int max_side_px = 4096;    // longer side cap (the gsd grows to fit); H.264 allows up to 8192
  OptionProblems check() const {
    return OptionProblems()
        .at_least("gsd_m", gsd_m, 0.0)
        .at_least("margin_m", margin_m, 0.0)
        .in_range("max_side_px", max_side_px, 64, 8192);
  }
};

// A canvas covering the given ground footprints (E, N metres), even-sized for 4:2:0 video.
// `native_gsd_m` is used when options.gsd_m is 0. Footprints empty: nullopt-like (width 0).
Canvas make_canvas(const std::vector<Polygon>& ground_footprints, double native_gsd_m, const CanvasOptions& options);

}  // namespace skystitch
