#include "skystitch/compose/compositor.h"

#include <stdexcept>

#include "skystitch/compose/exposure.h"
#include "skystitch/compose/multiband.h"
#include "skystitch/compose/seams.h"
#include "skystitch/compose/tiled_renderer.h"

namespace skystitch {

OptionProblems ComposeOptions::check() const {
  return OptionProblems()
      .in_range("bands", bands, 1, 8)
      .at_least("feather_px", feather_px, 1)
      .above("gain_noise_sigma", gain_noise_sigma, 0.0)
      .above("gain_prior_sigma", gain_prior_sigma, 0.0)
      .at_least("tile_px", tile_px, 16)
      .above("max_stretch", max_stretch, 1.0);
}

ComposeReport compose_panorama(const Canvas& canvas, const std::vector<ComposeSource>& sources,
                               const ComposeOptions& o, ThreadPool* pool, cv::Mat* pano, const ExposureModel* exposure) {
  o.check().throw_if_invalid("compose_panorama");
  if (!canvas.check()) throw std::invalid_argument("compose_panorama: empty canvas");
  if (sources.size() >= compose_detail::kNoLabel) throw std::invalid_argument("compose_panorama: at most 254 sources");
  for (const ComposeSource& s : sources)
    if (s.image == nullptr || s.image->type() != CV_8UC3) throw std::invalid_argument("compose_panorama: expects BGR");
  if (exposure != nullptr && exposure->size() != sources.size())
    throw std::invalid_argument("compose_panorama: the exposure model has " + std::to_string(exposure->size()) +
                                " sources, the frame set " + std::to_string(sources.size()));
  if (o.blend == BlendMode::kMultiBand) return compose_detail::render_multiband(canvas, sources, o, exposure, pool, pano);
  return compose_detail::render_tiled(canvas, sources, o, exposure, pool, pano);
}

}  // namespace skystitch
