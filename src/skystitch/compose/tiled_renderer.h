// The tiled renderer (feather and hard seams), compose_panorama()'s real-time path.
//
// Every canvas pixel is computed once, from the sources that cover it, without warping whole
// frames: the canvas is cut into tiles, and a tile that lies wholly inside one source's Voronoi cell
// (nearest frame centre), farther than the feather width from every other cell and from that
// frame's border, is one warp of that source. Only the tiles along seams and frame borders are
// blended pixel by pixel. The cross-fade weights are analytic: a source's weight falls linearly with
// its distance beyond the bisector between its centre and the nearest covering centre (a straight
// line, so a tile's distances are bounded by its corners), times a ramp at its own frame border.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/compose/compositor.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {
class ExposureModel;
namespace compose_detail {

// Composes into *pano (canvas-sized CV_8UC3). `exposure`: gains to draw with, instead of estimating
// them (null: estimated when options.gain_compensation).
ComposeReport render_tiled(const Canvas& canvas, const std::vector<ComposeSource>& sources, const ComposeOptions& options,
                           const ExposureModel* exposure, ThreadPool* pool, cv::Mat* pano);

}  // namespace compose_detail
}  // namespace skystitch
