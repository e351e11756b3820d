#include "skystitch/station/map_terrain.h"

#include <algorithm>
#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "skystitch/geometry/polygon.h"

namespace skystitch {

namespace {

// BGR colours of the classes (TerrainClass order): blue-grey, orange, green.
const cv::Scalar kClassColour[3] = {{170, 140, 110}, {0, 140, 255}, {60, 180, 60}};
const cv::Scalar kFallbackColour(0, 0, 230);

}  // namespace

Status write_frames_jsonl(const std::string& path, const std::vector<MapFrameRecord>& records,
                          const Mapper& mapper, const MapSources& scene) {
  std::ofstream out(path);
  for (const MapFrameRecord& r : records) {
    nlohmann::json j = {{"source", scene.sources[static_cast<size_t>(r.source)].id},
                        {"frame", r.frame},
                        {"t_us", r.t_us},
                        {"mapper_ms", r.mapper_ms},
                        {"match_ms", r.match_ms},
                        {"solve_ms", r.solve_ms},
                        {"solve_view_iterations", r.solve_view_iterations},
                        {"solve_iterations", r.solve_iterations},
                        {"terrain", enum_name(kTerrainClassNames, r.terrain.terrain)},
                        {"texture", r.terrain.texture},
                        {"ambiguity", r.terrain.ambiguity},
                        {"features", r.terrain.features},
                        {"keyframe", r.is_keyframe}};
    if (r.keyframe >= 0 && static_cast<size_t>(r.keyframe) < mapper.keyframes().size()) {
      const MapKeyframe& kf = mapper.keyframes()[static_cast<size_t>(r.keyframe)];
      j["keyframe_index"] = r.keyframe;
      j["placement"] = enum_name(kKeyframeStateNames, kf.state);
    } else {
      j["placement"] = enum_name(kKeyframeStateNames, KeyframeState::kUnplaced);
    }
    out << j.dump() << "\n";
  }
  if (!out) return Status::error(path + ": cannot write");
  return Status();
}

Status write_terrain_picture(const std::string& path, const cv::Mat& colour, const cv::Mat& weight,
                             const MapGeoref& georef, const Mapper& mapper, int max_px) {
  if (colour.empty() || colour.type() != CV_8UC3 || weight.size() != colour.size())
    return Status::error(path + ": no map to draw the terrain classes on");
  const double s = std::min(1.0, static_cast<double>(max_px) / std::max(colour.cols, colour.rows));
  cv::Mat base, mask;
  cv::resize(colour, base, cv::Size(), s, s, cv::INTER_AREA);
  cv::resize(weight > 0, mask, base.size(), 0, 0, cv::INTER_NEAREST);
  cv::Mat grey;
  cv::cvtColor(base, grey, cv::COLOR_BGR2GRAY);
  cv::cvtColor(grey, base, cv::COLOR_GRAY2BGR);
  base.setTo(cv::Scalar(255, 255, 255), mask == 0);
  cv::Mat fill = base.clone();
  std::vector<std::vector<cv::Point>> fallbacks;
  for (size_t k = 0; k < mapper.keyframes().size(); ++k) {
    const MapKeyframe& kf = mapper.keyframes()[k];
    if (kf.state == KeyframeState::kUnplaced) continue;
    const Polygon enu =
        transform_polygon(mapper.ground_from_cam(k), rectangle(-0.5, -0.5, kf.width - 0.5, kf.height - 0.5));
    if (enu.empty()) continue;
    std::vector<cv::Point> px;
    for (const Eigen::Vector2d& p : enu)
      px.emplace_back(cv::saturate_cast<int>((p.x() - georef.e_m) / georef.gsd_m * s),
                      cv::saturate_cast<int>((georef.n_m - p.y()) / georef.gsd_m * s));
    cv::fillConvexPoly(fill, px, kClassColour[static_cast<int>(kf.terrain.terrain)], cv::LINE_AA);
    if (kf.state == KeyframeState::kTelemetry) fallbacks.push_back(std::move(px));
  }
  cv::Mat out;
  cv::addWeighted(base, 0.55, fill, 0.45, 0.0, out);
  cv::polylines(out, fallbacks, true, kFallbackColour, std::max(1, out.cols / 600), cv::LINE_AA);
  // The legend, top left, in proportion to the picture.
  const double f = std::max(1.0, std::max(out.cols, out.rows) / 1000.0);
  const int line = static_cast<int>(18 * f);
  cv::rectangle(out, cv::Rect(4, 4, static_cast<int>(190 * f), 4 * line + static_cast<int>(8 * f)),
                cv::Scalar(255, 255, 255), cv::FILLED);
  const char* labels[4] = {"homogeneous", "repetitive", "heterogeneous", "placed by telemetry"};
  for (int i = 0; i < 4; ++i) {
    const cv::Rect swatch(static_cast<int>(10 * f), static_cast<int>(10 * f) + i * line,
                          static_cast<int>(14 * f), static_cast<int>(12 * f));
    if (i < 3)
      cv::rectangle(out, swatch, kClassColour[i], cv::FILLED);
    else
      cv::rectangle(out, swatch, kFallbackColour, std::max(1, static_cast<int>(2 * f)));
    cv::putText(out, labels[i], {static_cast<int>(30 * f), static_cast<int>(21 * f) + i * line},
                cv::FONT_HERSHEY_SIMPLEX, 0.45 * f, cv::Scalar(0, 0, 0), std::max(1, static_cast<int>(f)),
                cv::LINE_AA);
  }
  try {
    if (!cv::imwrite(path, out)) return Status::error(path + ": cannot write");
  } catch (const cv::Exception& e) {
    return Status::error(path + ": cannot write: " + e.what());
  }
  return Status();
}

nlohmann::json reprojection_json(const Mapper::ReprojectionStats& r) {
  return {{"rejected_points", r.rejected},
          {"own",
           {{"observations", r.own},
            {"median", r.own_median_px},
            {"p95", r.own_p95_px},
            {"max", r.own_max_px},
            {"beyond_3px", r.own_beyond_3px}}},
          {"carried",
           {{"observations", r.carried},
            {"median", r.carried_median_px},
            {"p95", r.carried_p95_px},
            {"max", r.carried_max_px},
            {"beyond_3px", r.carried_beyond_3px}}}};
}

nlohmann::json terrain_json(const int64_t frames[3], const int64_t keyframes[3], const int64_t not_tied[3]) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [c, name] : kTerrainClassNames) {
    const int i = static_cast<int>(c);
    j[name] = {{"frames", frames[i]}, {"keyframes", keyframes[i]}, {"not_tied", not_tied[i]}};
  }
  return j;
}

}  // namespace skystitch
