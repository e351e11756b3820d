// Composing a frame set into the panorama: Voronoi seams (each canvas pixel from the source whose
// frame centre is nearest, in panorama space, compose/seams.h), per-source per-channel gains
// (compose/exposure.h: estimated per call, or a model estimated once and reused), and blending
// across the seams by the tiled renderer (feather or hard seams, compose/tiled_renderer.h) or by
// multi-band pyramids (compose/multiband.h).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/util/enum_names.h"
#include "skystitch/util/options.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {

enum class BlendMode {
  kMultiBand,  // Laplacian-pyramid blending (Burt & Adelson), computed only in tiles a seam crosses
  kFeather,    // linear cross-fade over feather_px on each side of a seam, rendered tile by tile (fast)
  kNone,       // hard seams, rendered tile by tile
};
inline constexpr EnumName<BlendMode> kBlendModeNames[] = {
    {BlendMode::kMultiBand, "multiband"}, {BlendMode::kFeather, "feather"}, {BlendMode::kNone, "none"}};
inline const char* blend_mode_name(BlendMode mode) { return enum_name(kBlendModeNames, mode); }

struct ComposeOptions {
  BlendMode blend = BlendMode::kFeather;  // real time; kMultiBand hides exposure steps best, ~7x slower
  int bands = 4;                 // multi-band: pyramid levels below full resolution
  int feather_px = 16;           // feather: half-width of the cross-fade
  bool gain_compensation = true; // per-source B, G, R gains that equalise the overlaps
  double gain_noise_sigma = 10.0; // grey levels: how well overlap means agree once gains are right
  double gain_prior_sigma = 0.1;  // how far a gain may stray from 1
  int tile_px = 64;              // multi-band tile side
  double max_stretch = 8.0;      // an oblique frame's sky, and pixels covering more than this many times
                                 //   the ground of its steepest one, are cut before compositing (ground_crop.h)
  OptionProblems check() const;
};

struct ComposeSource {
  const cv::Mat* image = nullptr;                               // CV_8UC3 BGR frame
  Eigen::Matrix3d pano_from_cam = Eigen::Matrix3d::Identity();  // where it goes
};

struct ComposeReport {
  std::vector<cv::Vec3d> gains;  // per source, B, G, R (1 without compensation)
  std::vector<int> pixels;       // canvas pixels each source supplies
  int seam_tiles = 0;            // multi-band tiles computed
  int covered_pixels = 0;        // canvas pixels with any source
  double warp_ms = 0, seam_ms = 0, gain_ms = 0, blend_ms = 0;
};

class ExposureModel;

// Composes into *pano (resized to the canvas, CV_8UC3; uncovered pixels black). `exposure`: a model
// to draw the sources with (one entry per source) instead of estimating one (null: estimated when
// options.gain_compensation).
ComposeReport compose_panorama(const Canvas& canvas, const std::vector<ComposeSource>& sources,
                               const ComposeOptions& options, ThreadPool* pool, cv::Mat* pano,
                               const ExposureModel* exposure = nullptr);

}  // namespace skystitch
