#include "skystitch/station/stitch_run.h"

#include <algorithm>

#include <spdlog/spdlog.h>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/util/statistics.h"

namespace skystitch {

Result<Canvas> telemetry_canvas(const LocalEnu& enu, const std::vector<SourceSetup>& setups,
                                const std::vector<std::vector<TelemetrySample>>& telemetry, const CanvasOptions& options) {
  std::vector<Polygon> footprints;
  std::vector<double> gsds;
  for (size_t s = 0; s < setups.size() && s < telemetry.size(); ++s) {
    const auto& tel = telemetry[s];
    const size_t step = std::max<size_t>(1, tel.size() / 50);
    const CameraIntrinsics& in = setups[s].calibration.intrinsics;
    for (size_t k = 0; k < tel.size(); k += step) {
      CameraPose pose;
      if (!telemetry_pose(enu, setups[s].calibration, tel[k], &pose)) continue;
      const Eigen::Matrix3d g = ground_from_cam(in.camera_matrix, pose);
      // The footprint on the ground, limited to 3 altitudes from the nadir (near-horizon corners).
      Polygon poly = transform_polygon(g, rectangle(0, 0, in.width - 1, in.height - 1));
      if (poly.empty() || !g.allFinite()) continue;
      const Eigen::Vector2d centre = apply_homography(g, {(in.width - 1) / 2.0, (in.height - 1) / 2.0});
      const double limit = 3.0 * tel[k].alt_agl_m;
      for (Eigen::Vector2d& q : poly) {
        const Eigen::Vector2d d = q - centre;
        if (d.norm() > limit) q = centre + d * (limit / d.norm());
      }
      footprints.push_back(poly);
      gsds.push_back(tel[k].alt_agl_m / in.camera_matrix(0, 0));
    }
  }
  if (footprints.empty()) return Status::error("no telemetry row of any UAV is usable (all NaN?): nothing to place");
  const Canvas canvas = make_canvas(footprints, median(gsds), options);
  if (!canvas.check()) return Status::error("the footprints give an empty canvas");
  return canvas;
}

FrameSetStitcher::FrameSetStitcher(const GroundStation& station) : station_(station), filter_(station.make_filter()) {}

cv::Mat FrameSetStitcher::stitch(const FrameSet& set, FrameAlignment* alignment) {
  try {
    *alignment = station_.estimate(set, &filter_);
  } catch (const std::exception& e) {
    if (estimate_failures_++ == 0)
      spdlog::error("t={} us: alignment failed ({}); this frame set is composited from its priors (logged once, "
                    "counted)",
                    set.t_us, e.what());
    *alignment = station_.priors_only(set);
    filter_.reset();  // nothing of this frame set can carry over
  }
  if (alignment->steps.unreadable_features > 0 && unreadable_logged_++ == 0)
    spdlog::warn("t={} us: {} source(s) sent features that do not decode: matched with none (logged once)", set.t_us,
                 alignment->steps.unreadable_features);
  try {
    return station_.compose(set, alignment);
  } catch (const std::exception& e) {
    if (compose_failures_++ == 0)
      spdlog::error("t={} us: compositing failed ({}); the frame is written black (logged once, counted)", set.t_us,
                    e.what());
    return cv::Mat::zeros(station_.canvas().height, station_.canvas().width, CV_8UC3);
  }
}

}  // namespace skystitch
