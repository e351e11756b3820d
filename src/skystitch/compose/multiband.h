// Multi-band blending (Burt and Adelson): every frame warped whole, Voronoi seams, and Laplacian
// pyramids blended only in the tiles a seam crosses. Slower than the tiled renderer (about 7x on
// 2x6 HD); it hides exposure steps best.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/compose/compositor.h"
#include "skystitch/util/thread_pool.h"

namespace skystitch {
class ExposureModel;
namespace compose_detail {

// Composes into *pano (canvas-sized CV_8UC3). `exposure`: gains to apply instead of estimating them
// from the warped frames (null: estimated when options.gain_compensation).
ComposeReport render_multiband(const Canvas& canvas, const std::vector<ComposeSource>& sources,
                               const ComposeOptions& options, const ExposureModel* exposure, ThreadPool* pool,
                               cv::Mat* pano);

}  // namespace compose_detail
}  // namespace skystitch
