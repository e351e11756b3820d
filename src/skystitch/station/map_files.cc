#include "skystitch/station/map_files.h"

#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <optional>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/feature/feature_set.h"
#include "skystitch/geometry/rotation.h"
#include "skystitch/station/map_outputs.h"
#include "skystitch/station/map_terrain.h"
#include "skystitch/util/memory.h"
#include "skystitch/util/progress.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

namespace fs = std::filesystem;

OptionProblems MapSessionOptions::check() const {
  return OptionProblems()
      .nested("mapper", mapper.check())
      .nested("tiles", tiles.check())
      .nested("height_map", height_map.check())
      .nested("terrain", terrain.check())
      .at_least("gsd_m", gsd_m, 0.0)
      .at_least("preview_max_px", preview_max_px, 16)
      .at_least("max_map_pixels", max_map_pixels, int64_t{1})
      .at_least("threads", threads, 0)
      .in_range("preview_frame_px", preview_frame_px, 16, 4096)
      .at_least("preview_redraw_keyframes", preview_redraw_keyframes, 1);
}

// Frame k's input for the mapper from a packet (its features decoded), or an error.
Result<MapFrameInput> mapper_input(const FramePacket& p, int source, const CameraCalibration& c,
                                   const LocalEnu& enu, FeatureSet* features) {
  auto f = deserialize_features(p.features);
  if (!f.ok()) return Status::error("features: " + f.status().message());
  *features = std::move(*f);
  MapFrameInput in;
  in.source = source;
  in.frame = p.frame;
  in.t_us = p.t_us;
  in.image = &p.image;
  in.features = features;
  in.camera_matrix = c.intrinsics.camera_matrix;
  in.body_from_camera = c.body_from_camera;
  CameraPose reported;
  in.has_telemetry = telemetry_pose(enu, c, p.telemetry, &reported);
  in.telemetry = p.telemetry;
  in.flow_valid = p.flow.valid && p.flow.from_frame == p.frame - 1;
  in.now_from_prev = p.flow.now_from_prev;
  return in;
}

namespace {

nlohmann::json keyframe_json(const MapKeyframe& kf, const MapSources& scene, const LocalEnu& enu) {
  const Eigen::Vector3d c = kf.pose.centre();
  const Geodetic g = enu.geodetic_from_enu({c.x(), c.y(), 0.0});
  const Attitude a = attitude_from_rotation(
      enu_from_ned().transpose() * kf.pose.enu_from_cam() *
      scene.sources[static_cast<size_t>(kf.source)].calibration.body_from_camera.transpose());
  nlohmann::json j = {{"source", scene.sources[static_cast<size_t>(kf.source)].id},
                      {"frame", kf.frame},
                      {"t_us", kf.t_us},
                      {"state", enum_name(kKeyframeStateNames, kf.state)},
                      {"enu_m", {c.x(), c.y(), c.z()}},
                      {"lat_deg", g.lat_deg},
                      {"lon_deg", g.lon_deg},
                      {"attitude_deg", {a.roll_deg, a.pitch_deg, a.yaw_deg}},
                      {"pose", kf.pose.p},
                      {"predecessor_inliers", kf.predecessor_inliers},
                      {"map_ties", kf.map_ties},
                      {"ground_height_m", kf.ground_height_m},
                      {"terrain", enum_name(kTerrainClassNames, kf.terrain.terrain)}};
  if (kf.attitude_flagged) j["attitude_disagreement_deg"] = kf.attitude_disagreement_deg;
  // Images and telemetry check each other: how far the placement is from the GPS fix.
  if (kf.has_telemetry) {
    const Eigen::Vector3d fix =
        enu.enu_from_geodetic({kf.telemetry.lat_deg, kf.telemetry.lon_deg, enu.reference().alt_m});
    j["gps_offset_m"] = (c.head<2>() - fix.head<2>()).norm();
    j["altitude_offset_m"] = c.z() - kf.telemetry.alt_agl_m;
  }
  return j;
}

// The map's footprints, for the GeoJSON.
std::vector<FootprintFeature> footprints(const Mapper& mapper, const MapSources& scene) {
  std::vector<FootprintFeature> out;
  for (size_t k = 0; k < mapper.keyframes().size(); ++k) {
    const MapKeyframe& kf = mapper.keyframes()[k];
    if (kf.state == KeyframeState::kUnplaced) continue;
    FootprintFeature f;
    f.enu =
        transform_polygon(mapper.ground_from_cam(k), rectangle(-0.5, -0.5, kf.width - 0.5, kf.height - 0.5));
    if (f.enu.empty()) continue;
    f.properties_json = nlohmann::json({{"source", scene.sources[static_cast<size_t>(kf.source)].id},
                                        {"frame", kf.frame},
                                        {"t_us", kf.t_us},
                                        {"state", enum_name(kKeyframeStateNames, kf.state)},
                                        {"terrain", enum_name(kTerrainClassNames, kf.terrain.terrain)}})
                            .dump();
    out.push_back(std::move(f));
  }
  return out;
}

}  // namespace

void bucket_means(const std::vector<double>& v, double out[3]);

namespace {

// Per kind of tie (Mapper::TieKind), each tie's residual (Mapper::tie_residual_px).
std::array<std::vector<double>, 3> residuals_by_tie_kind(const Mapper& mapper, bool on_planes) {
  std::array<std::vector<double>, 3> out;
  for (size_t t = 0; t < mapper.ties().size(); ++t)
    out[static_cast<size_t>(mapper.tie_kind(t))].push_back(mapper.tie_residual_px(t, on_planes));
  return out;
}

double p95(const std::vector<double>& v) { return v.empty() ? 0.0 : quantile(v, 0.95); }

}  // namespace

void summarise(const Mapper& mapper, const std::vector<double>& frame_ms, MapSummary* s) {
  for (const MapKeyframe& kf : mapper.keyframes()) {
    s->registered += kf.state == KeyframeState::kRegistered;
    s->telemetry += kf.state == KeyframeState::kTelemetry;
    s->unplaced += kf.state == KeyframeState::kUnplaced;
    const int c = static_cast<int>(kf.terrain.terrain);
    ++s->terrain_keyframes[c];
    s->terrain_fallbacks[c] += kf.state != KeyframeState::kRegistered;
  }
  s->keyframes = static_cast<int64_t>(mapper.keyframes().size());
  s->ties = mapper.stats().ties;
  s->loops = mapper.stats().loops;
  s->dropped += mapper.stats().dropped;
  s->whole_solves = mapper.stats().whole_solves;
  s->relaxations = mapper.stats().relaxations;
  s->relax_s = mapper.stats().relax_s;
  s->rejected_pairs = mapper.stats().rejected_pairs;
  s->contradicting_pairs = mapper.stats().contradicting_pairs;
  const auto seams = residuals_by_tie_kind(mapper, false);
  const auto parallax = residuals_by_tie_kind(mapper, true);
  for (int kind = 0; kind < 3; ++kind) {
    s->seam_px[kind] = median(seams[kind]);
    s->parallax_px[kind] = median(parallax[kind]);
    s->parallax_p95_px[kind] = p95(parallax[kind]);
    s->seam_ties[kind] = static_cast<int64_t>(seams[kind].size());
  }
  bucket_means(frame_ms, s->ms_per_frame);
}

void summarise_seams_as_built(const Mapper& mapper, MapSummary* s) {
  const auto seams = residuals_by_tie_kind(mapper, false);
  for (int kind = 0; kind < 3; ++kind) {
    s->built_seam_px[kind] = median(seams[kind]);
    s->built_seam_p95_px[kind] = p95(seams[kind]);
  }
}

// Means over items 1-100, 101-1000, 1001-5000.
void bucket_means(const std::vector<double>& v, double out[3]) {
  const size_t bounds[4] = {0, 100, 1000, 5000};
  for (int b = 0; b < 3; ++b) {
    out[b] = 0.0;
    const size_t end = std::min(v.size(), bounds[b + 1]);
    if (end <= bounds[b]) continue;
    double sum = 0.0;
    for (size_t i = bounds[b]; i < end; ++i) sum += v[i];
    out[b] = sum / static_cast<double>(end - bounds[b]);
  }
}

namespace {

// One figure per kind of tie (Mapper::TieKind's order).
template <typename T>
nlohmann::json per_tie_kind(const T (&v)[3]) {
  return {{"sequential", v[0]}, {"loop", v[1]}, {"cross_source", v[2]}};
}

Status write_json(const std::string& path, const Mapper& mapper, const MapSources& scene, const MapSummary& s,
                  const MapGeoref& georef) {
  const LocalEnu enu(scene.reference);
  nlohmann::json j = {
      {"positioning", enum_name(kPositioningNames, mapper.options().positioning)},
      {"reference",
       {{"lat_deg", georef.reference.lat_deg},
        {"lon_deg", georef.reference.lon_deg},
        {"alt_m", georef.reference.alt_m}}},
      {"gsd_m", s.gsd_m},
      {"origin_enu_m", {georef.e_m, georef.n_m}},
      {"size_px", {s.width, s.height}},
      {"epsg", s.epsg},
      {"keyframes", s.keyframes},
      {"registered", s.registered},
      {"telemetry_fallbacks", s.telemetry},
      {"unplaced", s.unplaced},
      {"ties", s.ties},
      {"loops", s.loops},
      {"dropped", s.dropped},
      {"rms_px", s.rms_px},
      {"whole_solves", s.whole_solves},
      {"relaxations", s.relaxations},
      {"relax_s", s.relax_s},
      {"rejected_pairs", s.rejected_pairs},
      {"contradicting_pairs", s.contradicting_pairs},
      {"attitude_flagged", mapper.stats().attitude_flagged},
      {"telemetry_slide",
       {{"m", mapper.stats().telemetry_slide_m},
        {"source", mapper.stats().telemetry_slide_source < 0
                       ? std::string()
                       : scene.sources[static_cast<size_t>(mapper.stats().telemetry_slide_source)].id},
        {"frame", mapper.stats().telemetry_slide_frame}}},
      {"seam_residual_px", per_tie_kind(s.seam_px)},
      {"seam_residual_px_as_built", per_tie_kind(s.built_seam_px)},
      {"seam_residual_p95_px_as_built", per_tie_kind(s.built_seam_p95_px)},
      {"parallax_px", per_tie_kind(s.parallax_px)},
      {"parallax_p95_px", per_tie_kind(s.parallax_p95_px)},
      {"seam_ties", per_tie_kind(s.seam_ties)},
      {"ms_per_frame", {s.ms_per_frame[0], s.ms_per_frame[1], s.ms_per_frame[2]}},
      {"blend_ms_per_keyframe",
       {s.blend_ms_per_keyframe[0], s.blend_ms_per_keyframe[1], s.blend_ms_per_keyframe[2]}},
      {"tiles", {{"created", s.tiles}, {"spilled", s.tiles_spilled}, {"peak_bytes", s.peak_tile_bytes}}},
      {"seams",
       {{"cut", s.seams.cuts},
        {"overlap_difference", s.seams.overlap_difference()},
        {"seam_difference", s.seams.seam_difference()}}},
      {"heights",
       {{"range_samples", s.range_samples},
        {"parallax_samples", s.parallax_samples},
        {"parallax_tie_points", s.tie_points},
        {"parallax_outliers", s.parallax_outliers},
        {"cells", s.height_cells},
        {"ranger_flagged", s.ranger_flagged},
        {"ranger_minus_parallax_m", s.parallax_shift_m},
        {"ranger_vs_parallax_median_m", s.ranger_vs_parallax_median_m},
        {"ranger_vs_parallax_p95_m", s.ranger_vs_parallax_p95_m},
        {"gsd_m", s.height_gsd_m}}},
      {"drawn_on", s.orthorectified ? "heights" : "planes"},
      {"memory_mb",
       {{"after_frames", s.rss_mb[0]},
        {"after_final_solve", s.rss_mb[1]},
        {"with_heights", s.rss_mb[2]},
        {"composed", s.rss_mb[3]},
        {"written", s.rss_mb[4]},
        {"peak", s.peak_rss_mb},
        {"phase_peaks",
         {{"frames", s.phase_peak_mb[0]},
          {"final_solve", s.phase_peak_mb[1]},
          {"heights", s.phase_peak_mb[2]},
          {"compose", s.phase_peak_mb[3]},
          {"write", s.phase_peak_mb[4]}}},
        {"final_solve_added_at_peak", s.solve_peak_added_mb},
        {"bound", s.max_memory_bytes / 1048576.0},
        {"ties", s.tie_mb},
        {"keyframes",
         {{"all", s.keyframe_store.bytes / 1048576.0},
          {"peak_in_memory", s.keyframe_store.peak_resident_bytes / 1048576.0},
          {"bound", mapper.options().keyframe_store.max_memory_bytes / 1048576.0},
          {"spilled", s.keyframe_store.spilled},
          {"read_back", s.keyframe_store.reloaded},
          {"errors", mapper.store_errors()}}}}},
      {"final_solve",
       {{"views", s.solve_views},
        {"views_fitted_after", s.solve_views_after},
        {"max_memory_bytes", mapper.options().graph.max_memory_bytes}}},
      {"terrain", terrain_json(s.terrain_frames, s.terrain_keyframes, s.terrain_fallbacks)},
      {"reprojection_px", reprojection_json(mapper.reprojection_stats())},
      {"xyz", {{"tiles", s.xyz.tiles}, {"min_zoom", s.xyz.min_zoom}, {"max_zoom", s.xyz.max_zoom}}},
      {"seconds", s.seconds}};
  nlohmann::json list = nlohmann::json::array();
  for (const MapKeyframe& kf : mapper.keyframes()) list.push_back(keyframe_json(kf, scene, enu));
  j["frames"] = std::move(list);
  std::ofstream out(path);
  out << j.dump(1) << "\n";
  if (!out) return Status::error(path + ": cannot write");
  return Status();
}

// The height rasters over the ENU box (e_min, n_min, e_max, n_max) of the keyframes' footprints.
Result<HeightMap> make_heights(const Mapper& mapper, const Eigen::Vector4d& box, const MapSessionOptions& o,
                               MapSummary* s, ThreadPool* pool) {
  const std::vector<HeightSample> ranger = mapper.range_samples();
  std::vector<HeightSample> parallax = mapper.parallax_samples();
  s->tie_points = static_cast<int64_t>(parallax.size());
  int corners = o.height_map.dense_points;
  if (corners > 0 && o.max_memory_bytes > 0 && !mapper.ties().empty()) {
    // The heights' memory grows with their samples (the grids and fits over them: about
    // kHeightBytesPerSample each, 768 MB for 4.0 million measured), and about half the corners
    // tracked become samples (587 of 1500 per tie over bench/map_cost.sh's survey): fewer corners
    // per tie where the bound leaves too little.
    constexpr int64_t kHeightBytesPerSample = 200;
    const int64_t left = o.max_memory_bytes - resident_bytes();
    const int64_t samples = left / kHeightBytesPerSample - static_cast<int64_t>(parallax.size());
    const int fit = static_cast<int>(
        std::clamp<int64_t>(2 * samples / static_cast<int64_t>(mapper.ties().size()), 0, corners));
    if (fit < corners)
      spdlog::warn(
          "the heights keep within --max-memory {} MB: {} corners tracked per tie instead of {} "
          "(--dense-points)",
          o.max_memory_bytes >> 20, fit, corners);
    corners = fit;
  }
  if (corners > 0) {
    Stopwatch watch;
    const std::vector<HeightSample> dense = mapper.dense_parallax_samples(corners, 1.0, pool);
    parallax.insert(parallax.end(), dense.begin(), dense.end());
    spdlog::info(
        "dense parallax: {} ground points tracked between tied keyframes, beside the ties' own {}, in {:.1f} "
        "s",
        dense.size(), s->tie_points, watch.elapsed_s());
  }
  s->range_samples = static_cast<int64_t>(ranger.size());
  s->parallax_samples = static_cast<int64_t>(parallax.size());
  auto heights = build_height_map(ranger, parallax, box, o.height_map);
  if (!heights.ok()) return heights.status();
  s->height_cells = cv::countNonZero(heights->fused == heights->fused);  // NaN != NaN
  s->ranger_flagged = heights->ranger_flagged;
  s->parallax_outliers = heights->parallax_outliers;
  s->height_gsd_m = heights->gsd_m;
  s->parallax_shift_m = heights->parallax_shift_m;
  s->ranger_vs_parallax_median_m = heights->ranger_vs_parallax_median_m;
  s->ranger_vs_parallax_p95_m = heights->ranger_vs_parallax_p95_m;
  if (s->ranger_flagged > 0)
    spdlog::warn(
        "{} of {} rangefinder readings disagree with the images' heights by more than {:.2f} m: left out "
        "of the fused heights",
        s->ranger_flagged, ranger.size(), o.height_map.outlier_m);
  return heights;
}

Status write_heights(const HeightMap& heights, const MapSources& scene, const std::string& out_dir,
                     const MapSessionOptions& o) {
  const MapGeoref georef{scene.reference, heights.e0, heights.n0, heights.gsd_m};
  const std::pair<const char*, const cv::Mat*> rasters[] = {{"heights.tif", &heights.fused},
                                                            {"heights_ranger.tif", &heights.ranger},
                                                            {"heights_parallax.tif", &heights.parallax}};
  for (const auto& [name, raster] : rasters) {
    if (Status st = write_height_geotiff((fs::path(out_dir) / name).string(), *raster, georef, o.crs); !st)
      return st;
  }
  const std::string png = (fs::path(out_dir) / "heights.png").string();
  if (!cv::imwrite(png, height_picture(heights.fused, o.preview_max_px, "height (m, ENU up)")))
    return Status::error(png + ": cannot write");
  return Status();
}

// The ENU box of the placed keyframes' footprints.
Eigen::Vector4d footprint_box(const Mapper& mapper, const MapSources& scene) {
  Eigen::Vector4d box(1e300, 1e300, -1e300, -1e300);
  for (const FootprintFeature& f : footprints(mapper, scene)) {
    for (const Eigen::Vector2d& p : f.enu) {
      box[0] = std::min(box[0], p.x()), box[1] = std::min(box[1], p.y());
      box[2] = std::max(box[2], p.x()), box[3] = std::max(box[3], p.y());
    }
  }
  return box;
}

// One line per tie (an overlap of two keyframes): the keyframes, its kind, its points, where the
// map's seam between them meets (px) and how far apart they would be drawn each on its own plane:
// the overlap's parallax (px).
Status write_overlaps_jsonl(const std::string& path, const Mapper& mapper, const MapSources& scene) {
  static constexpr const char* kKinds[] = {"sequential", "loop", "cross_source"};
  std::ofstream out(path);
  auto frame = [&](int k) {
    const MapKeyframe& kf = mapper.keyframes()[static_cast<size_t>(k)];
    return nlohmann::json(
        {{"source", scene.sources[static_cast<size_t>(kf.source)].id}, {"frame", kf.frame}, {"keyframe", k}});
  };
  for (size_t t = 0; t < mapper.ties().size(); ++t) {
    const TiePoints& tie = mapper.ties()[t];
    int64_t points = 0;
    for (size_t m = 0; m < tie.points.size(); ++m) points += !tie.is_rejected(m);
    out << nlohmann::json({{"a", frame(tie.i)},
                           {"b", frame(tie.j)},
                           {"kind", kKinds[static_cast<int>(mapper.tie_kind(t))]},
                           {"points", points},
                           {"seam_px", mapper.tie_residual_px(t)},
                           {"parallax_px", mapper.tie_residual_px(t, true)}})
               .dump()
        << "\n";
  }
  if (!out) return Status::error(path + ": cannot write");
  return Status();
}

}  // namespace

// Blends the keyframes, renders the map and writes its files.
Status write_map(const Mapper& mapper, const MapSources& scene, const std::string& out_dir,
                 const MapSessionOptions& o, const std::vector<MapFrameRecord>& records, MapSummary* s,
                 ThreadPool* pool) {
  TileMapOptions to = o.tiles;
  const bool own_spill = to.spill_dir.empty();
  if (own_spill) to.spill_dir = (fs::path(out_dir) / "tiles.spill").string();
  // GDAL's cache while writing: the keyframes' share, spilled by then (below); an eighth of a process bound.
  int64_t raster_cache =
      std::max<int64_t>(kMemoryFloorBytes, mapper.options().keyframe_store.max_memory_bytes);
  if (o.max_memory_bytes > 0) raster_cache = std::max<int64_t>(kMemoryFloorBytes, o.max_memory_bytes / 8);
  const Eigen::Vector2d origin(0.0, 0.0);
  int failed = 0;
  std::vector<double> blend_ms;
  std::optional<HeightMap> heights;
  reset_peak_resident();
  if (o.heights) {
    // A map too large for its height raster keeps its orthomosaic, drawn on planes.
    auto made = make_heights(mapper, footprint_box(mapper, scene), o, s, pool);
    if (made.ok())
      heights = std::move(*made);
    else
      spdlog::warn("{}; the map is drawn without heights", made.status().message());
  }
  // Matching and the heights are done: the keyframes' memory is the rasters' now (the composition
  // reads each keyframe once, from the spill directory where it is not in memory).
  if (Status st = mapper.trim_keyframe_memory(0); !st) spdlog::warn("{}: kept in memory", st.message());
  return_free_memory();
  s->rss_mb[2] = resident_mb();
  s->phase_peak_mb[2] = peak_resident_mb();
  reset_peak_resident();
  if (o.max_memory_bytes > 0) {
    // The tiles take what the heights left of the bound, beside GDAL's cache.
    const int64_t left = o.max_memory_bytes - static_cast<int64_t>(s->rss_mb[2] * 1048576.0) - raster_cache;
    if (left < kMemoryFloorBytes)
      spdlog::warn("with the heights the map holds {:.0f} MB of --max-memory {} MB: its tiles take {} MB",
                   s->rss_mb[2], o.max_memory_bytes >> 20, kMemoryFloorBytes >> 20);
    to.max_memory_bytes = std::max<int64_t>(kMemoryFloorBytes, std::min(to.max_memory_bytes, left));
  }
  TileMap tiles(to);
  // Over measured heights every keyframe is orthorectified; without, each lies on its own plane.
  const HeightMap* drawn_on = heights && o.orthorectify ? &*heights : nullptr;
  s->orthorectified = drawn_on != nullptr;
  if (Status st = mapper.compose(&tiles, origin, s->gsd_m, &failed, &blend_ms, drawn_on); !st) return st;
  bucket_means(blend_ms, s->blend_ms_per_keyframe);
  s->rss_mb[3] = resident_mb();
  s->phase_peak_mb[3] = peak_resident_mb();
  reset_peak_resident();
  if (failed > 0) spdlog::warn("{} keyframes could not be blended (folded or damaged)", failed);
  const cv::Rect extent = tiles.extent();
  if (extent.empty()) return Status::error("map: no keyframe was placed: nothing to write");
  if (static_cast<int64_t>(extent.width) * extent.height > o.max_map_pixels)
    return Status::error(fmt::format("map: {}x{} px at {:.3f} m/px exceeds {} px: choose a coarser --gsd",
                                     extent.width, extent.height, s->gsd_m, o.max_map_pixels));
  s->tiles = tiles.stats().tiles;
  s->seams = tiles.stats().seams;
  MapGeoref georef;
  set_raster_cache_bytes(raster_cache);
  if (Status st = write_rasters(tiles, extent, mapper, scene, out_dir, o, s, &georef); !st) return st;
  s->tiles_spilled = tiles.stats().spilled;
  s->peak_tile_bytes = tiles.stats().peak_resident_bytes;
  if (Status st = write_frames_jsonl((fs::path(out_dir) / "frames.jsonl").string(), records, mapper, scene);
      !st)
    return st;
  if (Status st = write_overlaps_jsonl((fs::path(out_dir) / "overlaps.jsonl").string(), mapper, scene); !st)
    return st;
  if (Status st = write_footprints_geojson((fs::path(out_dir) / "footprints.geojson").string(),
                                           LocalEnu(scene.reference), footprints(mapper, scene));
      !st)
    return st;
  if (heights) {
    if (Status st = write_heights(*heights, scene, out_dir, o); !st) return st;
  }
  std::error_code ec;
  if (own_spill) fs::remove_all(to.spill_dir, ec);
  s->phase_peak_mb[4] = peak_resident_mb();
  return_free_memory();
  s->rss_mb[4] = resident_mb();
  for (double peak : s->phase_peak_mb) s->peak_rss_mb = std::max(s->peak_rss_mb, peak);
  s->keyframe_store = mapper.store_stats();
  return write_json((fs::path(out_dir) / "map.json").string(), mapper, scene, *s, georef);
}

}  // namespace skystitch
