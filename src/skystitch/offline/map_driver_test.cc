// `skystitch map` end to end (issue 15): simulated paths mapped and measured against their truth,
// and the real Brighton survey as a path, its GeoTIFF against the photos' EXIF footprints.
#include "skystitch/offline/map_driver.h"

#include <algorithm>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "skystitch/eval/map_eval.h"
#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/map/map_export.h"
#include "skystitch/offline/importer.h"
#include "skystitch/sim/testing.h"

namespace skystitch {
namespace {

namespace fs = std::filesystem;

// A small, quick path scene: 640 x 512 cameras at 20 m, 2 frames/s, the default wind and GPS errors.
SimulatorOptions path_scene(PathShape shape, double seconds, double speed) {
  SimulatorOptions o = testing::one_uav_options(640, 512, false);
  o.formation.path = true;
  o.formation.path_shape = shape;
  o.formation.speed_mps = speed;
  o.fps = 2.0;
  o.seconds = seconds;
  return o;
}

MapRunOptions quiet_map(Positioning positioning) {
  MapRunOptions o;
  o.progress = false;
  o.mapper.positioning = positioning;
  return o;
}

struct Mapped {
  MapSummary summary;
  MapEvalReport eval;
};

Mapped map_and_eval(const std::string& scene, const std::string& out, const MapRunOptions& o) {
  Mapped m;
  auto s = map_scene(scene, out, o);
  EXPECT_TRUE(s.ok()) << s.status().message();
  if (!s.ok()) return m;
  m.summary = *s;
  auto e = evaluate_map(scene, out);
  EXPECT_TRUE(e.ok()) << e.status().message();
  if (e.ok()) m.eval = *e;
  std::fputs(format_map_eval_table(m.eval).c_str(), stdout);
  return m;
}

std::vector<nlohmann::json> read_jsonl(const std::string& path) {
  std::vector<nlohmann::json> out;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) out.push_back(nlohmann::json::parse(line));
  return out;
}

int count_where(const std::vector<nlohmann::json>& rows, const std::string& key, const std::string& value) {
  int n = 0;
  for (const nlohmann::json& r : rows) n += r.value(key, std::string()) == value;
  return n;
}

const MapErrorStats& stats(const Mapped& m, const std::string& alignment) {
  static const MapErrorStats none;
  const MapErrorStats* s = m.eval.find(alignment);
  EXPECT_NE(s, nullptr) << alignment;
  return s ? *s : none;
}

// A 120 m strip: with GPS the map is true to a GSD over a few footprints and ends within the GPS's
// own error; GPS-denied (one fix where it starts, altitude and attitude after) and images-only
// drift is reported and bounded; the files are what a GIS reads.
TEST(MapDriver, AStripIsMappedTrueLocallyAndEndsWithinTheGpsError) {
  testing::TempDir dir("map_strip");
  testing::simulate(path_scene(PathShape::kLine, 24.0, 5.0), dir.file("scene"));
  const Mapped gps = map_and_eval(dir.file("scene"), dir.file("gps"), quiet_map(Positioning::kGps));
  EXPECT_GE(gps.summary.keyframes, 20);
  EXPECT_EQ(gps.summary.unplaced, 0);
  // The memory by phase (map.json memory_mb): each phase's at most the peak.
  for (const double mb : gps.summary.rss_mb) {
    EXPECT_GT(mb, 10.0);
    EXPECT_LE(mb, gps.summary.peak_rss_mb);
  }
  EXPECT_LE(stats(gps, "local").median_gsd, 1.0);
  EXPECT_LE(stats(gps, "local").p95_gsd, 3.0);
  // Telemetry alone misplaces a frame's points by its GPS error, tens of GSD apart from its neighbours'.
  EXPECT_LE(stats(gps, "similarity").median_gsd, 5.0);
  EXPECT_LE(stats(gps, "none").end_error_m,
            1.5 * gps.eval.gps_error_median_m + 0.005 * gps.eval.path_length_m);

  const Mapped denied = map_and_eval(dir.file("scene"), dir.file("denied"), quiet_map(Positioning::kDenied));
  EXPECT_LE(stats(denied, "local").median_gsd, 1.0);
  EXPECT_LE(stats(denied, "start-similarity").end_error_share, 0.02);  // 500 m: 0.01 % (bench/map_strip.sh)

  const Mapped images = map_and_eval(dir.file("scene"), dir.file("images"), quiet_map(Positioning::kImages));
  EXPECT_EQ(images.summary.unplaced, 0);
  EXPECT_LE(stats(images, "local").median_gsd, 1.0);
  EXPECT_LE(stats(images, "start-similarity").end_error_share, 0.10);

  auto tif = read_geotiff_info(dir.file("gps") + "/map.tif");
  ASSERT_TRUE(tif.ok()) << tif.status().message();
  EXPECT_EQ(tif->epsg, 32648);  // the simulator's reference (1.30 N, 103.78 E) lies in UTM 48N
  EXPECT_TRUE(tif->has_alpha);
  EXPECT_EQ(tif->bands, 4);
  std::ifstream geojson(dir.file("gps") + "/footprints.geojson");
  const nlohmann::json fc = nlohmann::json::parse(geojson);
  EXPECT_EQ(static_cast<int64_t>(fc.at("features").size()), gps.summary.keyframes);
  EXPECT_EQ(fc.at("features")[0].at("geometry").at("coordinates")[0].size(), 5u);  // a closed quad
  std::ifstream map_json(dir.file("gps") + "/map.json");
  const nlohmann::json mj = nlohmann::json::parse(map_json);
  EXPECT_LT(mj.at("telemetry_slide").at("m").get<double>(), 2.0);  // a simulated GPS agrees with the images
  // Every frame classed (the bundled photo: heterogeneous), the map cut into web tiles.
  const std::vector<nlohmann::json> frames = read_jsonl(dir.file("gps") + "/frames.jsonl");
  EXPECT_EQ(static_cast<int64_t>(frames.size()), gps.summary.source_frames);
  EXPECT_GE(count_where(frames, "terrain", "heterogeneous"), static_cast<int>(0.95 * frames.size()));
  EXPECT_EQ(mj.at("terrain").at("heterogeneous").at("keyframes").get<int64_t>(), gps.summary.keyframes);
  EXPECT_GT(gps.summary.xyz.tiles, 4);
  EXPECT_TRUE(fs::exists(dir.file("gps") + "/xyz/tiles.json"));
  EXPECT_TRUE(fs::exists(dir.file("gps") + "/terrain.png"));
}

// Ground of one patch repeated is classed repetitive, blank ground homogeneous; with nothing to tie,
// blank ground's keyframes are placed by their telemetry, and frames.jsonl and terrain.png say so.
TEST(MapDriver, RepetitiveAndBlankGroundAreClassedAndBlankFallsBackToTelemetry) {
  testing::TempDir dir("map_terrain");
  for (const Surface surface : {Surface::kRepeat, Surface::kUniform}) {
    SimulatorOptions o = path_scene(PathShape::kLine, 8.0, 4.0);
    o.camera.width = 320;
    o.camera.height = 256;
    o.ground.surface = surface;
    const std::string name = enum_name(kSurfaceNames, surface);
    testing::simulate(o, dir.file(name));
    auto s = map_scene(dir.file(name), dir.file(name + "_map"), quiet_map(Positioning::kGps));
    ASSERT_TRUE(s.ok()) << s.status().message();
    const std::vector<nlohmann::json> frames = read_jsonl(dir.file(name + "_map/frames.jsonl"));
    ASSERT_EQ(static_cast<int64_t>(frames.size()), s->source_frames);
    if (surface == Surface::kRepeat) {
      EXPECT_GE(count_where(frames, "terrain", "repetitive"), static_cast<int>(0.9 * frames.size()));
    } else {
      EXPECT_EQ(count_where(frames, "terrain", "homogeneous"), static_cast<int>(frames.size()));
      EXPECT_EQ(count_where(frames, "placement", "telemetry"), static_cast<int>(frames.size()));
      EXPECT_EQ(s->terrain_fallbacks[static_cast<int>(TerrainClass::kHomogeneous)], s->keyframes);
    }
    EXPECT_TRUE(fs::exists(dir.file(name + "_map/terrain.png")));
  }
}

const HeightErrorStats& height_stats(const Mapped& m, const std::string& raster) {
  static const HeightErrorStats none;
  for (const HeightErrorStats& h : m.eval.heights)
    if (h.raster == raster) return h;
  ADD_FAILURE() << "no " << raster;
  return none;
}

// A strip over hills (3 m of relief in 25 m waves) with a lidar: heights from the ranger and from the
// images' parallax against the relief, and the map drawn over them, where drawn on planes the
// overlaps would part by their parallax.
TEST(MapDriver, AStripOverHillsIsMappedWithItsHeights) {
  testing::TempDir dir("map_hills");
  SimulatorOptions o = path_scene(PathShape::kLine, 24.0, 5.0);
  o.ground.relief = {ReliefShape::kHills, 3.0, 25.0};
  o.rangefinder.kind = RangefinderKind::kLidar;
  testing::simulate(o, dir.file("scene"));
  const Mapped gps = map_and_eval(dir.file("scene"), dir.file("gps"), quiet_map(Positioning::kGps));
  EXPECT_TRUE(gps.summary.orthorectified);
  EXPECT_GE(gps.summary.range_samples, 40);
  EXPECT_GE(gps.summary.parallax_samples, 1000);
  EXPECT_LE(height_stats(gps, "heights_ranger.tif").rmse_under_path_m, 0.3);
  EXPECT_LE(height_stats(gps, "heights_parallax.tif").rmse_under_path_m, 0.3);
  EXPECT_LE(height_stats(gps, "heights.tif").rmse_under_path_m, 0.3);
  EXPECT_GE(height_stats(gps, "heights_ranger.tif").under_path, 200);
  EXPECT_GT(gps.summary.parallax_px[0], 3.0 * gps.summary.seam_px[0]);
  EXPECT_LE(gps.summary.seam_px[0], 1.0);
  // Each overlap's parallax (overlaps.jsonl): a line per tie, with the figures the summary's medians
  // are made of; over 3 m hills at 20 m, drawn on planes the overlaps part by pixels, not tenths.
  const std::vector<nlohmann::json> overlaps = read_jsonl(dir.file("gps") + "/overlaps.jsonl");
  ASSERT_EQ(static_cast<int64_t>(overlaps.size()), gps.summary.ties);
  std::vector<double> sequential;
  for (const nlohmann::json& t : overlaps) {
    EXPECT_GT(t.at("points").get<int>(), 0);
    EXPECT_NE(t.at("a").at("keyframe"), t.at("b").at("keyframe"));
    if (t.at("kind") == "sequential") sequential.push_back(t.at("parallax_px").get<double>());
  }
  ASSERT_EQ(static_cast<int64_t>(sequential.size()), gps.summary.seam_ties[0]);
  std::nth_element(sequential.begin(), sequential.begin() + sequential.size() / 2, sequential.end());
  EXPECT_NEAR(sequential[sequential.size() / 2], gps.summary.parallax_px[0],
              0.2 * gps.summary.parallax_px[0]);
  EXPECT_GT(gps.summary.parallax_px[0], 1.0);
  // Every keyframe but the first is cut in along a seam, which runs where keyframe and map agree
  // better than over their overlaps as a whole (500 m at 1280 x 1024: 2.3 against 2.6 grey levels
  // over the heights, 15.0 against 24.7 drawn on planes).
  EXPECT_GE(gps.summary.seams.cuts, gps.summary.registered - 2);
  EXPECT_LT(gps.summary.seams.seam_difference(), gps.summary.seams.overlap_difference());
  // Measured 0.45 and 4.13 GSD (0.88 and more before the dense parallax points and the planes; the
  // p95 is the path's ends, seen once; 500 m at 1280 x 1024, bench/map_strip.sh: 0.27 and 1.61).
  EXPECT_LE(stats(gps, "local").median_gsd, 1.0);
  EXPECT_LE(stats(gps, "local").p95_gsd, 6.0);
  EXPECT_GT(gps.summary.parallax_samples, 3 * gps.summary.tie_points);  // the dense points
  auto heights = read_height_samples(dir.file("gps") + "/heights.tif");
  ASSERT_TRUE(heights.ok()) << heights.status().message();
  EXPECT_GT(heights->size(), 10000u);
  // Images only: the heights are the map's, up to its unknown scale (the first camera assumed at
  // 50 m, here about 20 m up): after the fitted scale they are as true as the GPS map's.
  const Mapped images = map_and_eval(dir.file("scene"), dir.file("images"), quiet_map(Positioning::kImages));
  const HeightErrorStats parallax = height_stats(images, "heights_parallax.tif");
  EXPECT_GT(parallax.fitted_scale, 0.3);
  EXPECT_LT(parallax.fitted_scale, 0.7);
  EXPECT_LE(parallax.rmse_under_path_m, 0.45);  // measured 0.28 (unfitted, the map's units: twice that)
}

// A three-strip lawnmower survey: the strips tie to each other (loops closed) and meet within 2 px.
TEST(MapDriver, ALawnmowerSurveyClosesLoopsWhereItsStripsMeet) {
  testing::TempDir dir("map_lawnmower");
  SimulatorOptions o = path_scene(PathShape::kLawnmower, 40.0, 4.0);
  testing::simulate(o, dir.file("scene"));
  MapRunOptions options = quiet_map(Positioning::kGps);
  options.preview = true;  // as the live map keeps it
  options.preview_redraw_keyframes = 5;
  // A process bound below what the program itself takes: every part keeps to its floor (the
  // keyframes' pictures and features 4 MB, the final solve and the tiles 16 MB each), the loops
  // reading older strips back from disk, and the map is as good.
  options.max_memory_bytes = 1;
  // Its 29 keyframes relaxed together at 8 and 24 (MapperOptions::relax_first: 64 by default).
  options.mapper.relax_first = 8;
  const Mapped m = map_and_eval(dir.file("scene"), dir.file("map"), options);
  const KeyframeStoreStats& ks = m.summary.keyframe_store;
  std::printf(
      "[ map ] keyframes %.1f MB, at most %.2f in memory; %ld spilled, %ld read back; tiles at most %.1f MB; "
      "final solve %ld views + %ld after\n",
      ks.bytes / 1048576.0, ks.peak_resident_bytes / 1048576.0, static_cast<long>(ks.spilled),
      static_cast<long>(ks.reloaded), m.summary.peak_tile_bytes / 1048576.0,
      static_cast<long>(m.summary.solve_views), static_cast<long>(m.summary.solve_views_after));
  EXPECT_GT(ks.bytes, 6ll << 20);
  EXPECT_LE(ks.peak_resident_bytes, (4ll << 20) + ks.bytes / ks.keyframes * 2);
  EXPECT_GT(ks.reloaded, 0);
  EXPECT_EQ(m.summary.keyframes, ks.keyframes);
  EXPECT_LE(m.summary.peak_tile_bytes, kMemoryFloorBytes);
  EXPECT_LE(m.summary.solve_views, kMemoryFloorBytes / kSolveBytesPerView);
  // A tie keeps at most 100 points of its own and 100 carried from the older keyframe's other ties
  // (MapperOptions::max_carried_per_tie): measured 15.8 KB a tie; with all of them carried, 27.7.
  std::printf("[ map ] ties %.1f KB each\n", m.summary.tie_mb * 1024.0 / static_cast<double>(m.summary.ties));
  EXPECT_LT(m.summary.tie_mb * 1024.0 / static_cast<double>(m.summary.ties), 20.0);
  EXPECT_GT(m.summary.loops, 0);
  EXPECT_GT(m.summary.seam_ties[1], 5);
  EXPECT_LT(m.summary.seam_px[1], 2.0);
  std::printf(
      "[ map ] seams as built (before the final solve): loops %.3f px (p95 %.3f), along the path %.3f; "
      "%ld loop regions re-solved; %ld relaxations in %.2f s\n",
      m.summary.built_seam_px[1], m.summary.built_seam_p95_px[1], m.summary.built_seam_px[0],
      static_cast<long>(m.summary.whole_solves), static_cast<long>(m.summary.relaxations), m.summary.relax_s);
  // The whole map relaxed each time it grew by half (MapperOptions::relax_growth), at least a window
  // (16 keyframes) apart.
  int64_t relaxations = 0;
  for (int64_t at = 8; at <= m.summary.keyframes; at = std::max(at + 16, (at * 3 + 1) / 2)) ++relaxations;
  EXPECT_EQ(relaxations, 2);
  EXPECT_EQ(m.summary.relaxations, relaxations);
  // The incremental solves move the earlier keyframes a loop reaches (MapperOptions::move_loop_ends):
  // measured 0.024 px median and 0.030 p95 (at 965de69 0.029 and 0.034; held fixed there, 0.037 and
  // 0.047).
  EXPECT_LT(m.summary.built_seam_p95_px[1], 0.04);
  EXPECT_LE(stats(m, "local").median_gsd, 1.0);
  // The loops closed moved keyframes drawn earlier: the preview was drawn again where they are.
  std::printf("[ map ] preview drawn again %ld times, keyframes moved up to %.2f preview px\n",
              static_cast<long>(m.summary.preview_redraws), m.summary.preview_redraw_shift_px);
  EXPECT_GE(m.summary.preview_redraws, 1);
  EXPECT_GT(m.summary.preview_redraw_shift_px, 1.0);  // measured 10.2: drawn once, it would be that far off
}

// Two UAVs crossing: one map, tied where they cross within 2 px.
TEST(MapDriver, TwoCrossingUavsMakeOneMapTiedAtTheCrossing) {
  testing::TempDir dir("map_cross");
  testing::simulate(path_scene(PathShape::kCross, 20.0, 4.0), dir.file("scene"));
  const Mapped m = map_and_eval(dir.file("scene"), dir.file("map"), quiet_map(Positioning::kGps));
  EXPECT_GT(m.summary.seam_ties[2], 2);
  EXPECT_LT(m.summary.seam_px[2], 2.0);
  EXPECT_EQ(m.summary.unplaced, 0);
}

// The real Brighton survey flown as one path: a GeoTIFF that GDAL reads, in WGS84, whose corners
// lie within 5 m of the box around the photos' EXIF footprints.
TEST(MapDriver, TheBrightonSurveyMapsWithinFiveMetresOfItsExifFootprints) {
  const std::string images = testing::shared_data_dir() + "/brighton_beach/images";
  if (!fs::exists(images)) GTEST_SKIP() << images << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("map_brighton");
  ImportOptions io;
  io.progress = false;
  auto imported = import_scene(images, dir.file("scene"), io);
  ASSERT_TRUE(imported.ok()) << imported.status().message();
  MapRunOptions o = quiet_map(Positioning::kGps);
  o.crs = MapCrs::kWgs84;
  o.gsd_m = 0.05;
  o.frames.uav.orb.max_features = 3000;
  o.mapper.keyframe_store.max_memory_bytes = 8 << 20;  // a few of the 4000 x 3000 photos: the rest spilled
  auto summary = map_scene(dir.file("scene"), dir.file("map"), o);
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_GT(summary->keyframe_store.reloaded, 0);
  EXPECT_GT(summary->keyframe_store.bytes, 4 * o.mapper.keyframe_store.max_memory_bytes);
  EXPECT_EQ(summary->keyframes, 18);
  EXPECT_EQ(summary->unplaced, 0);
  auto tif = read_geotiff_info(dir.file("map") + "/map.tif");
  ASSERT_TRUE(tif.ok()) << tif.status().message();
  EXPECT_EQ(tif->epsg, 4326);
  EXPECT_TRUE(tif->has_alpha);

  auto scene = RecordedScene::open(dir.file("scene"));
  ASSERT_TRUE(scene.ok());
  const LocalEnu enu(scene->info().reference);
  const RecordedUav& uav = scene->uavs()[0];
  Eigen::Vector4d exif(1e9, 1e9, -1e9, -1e9);  // e_min, n_min, e_max, n_max
  for (const TelemetrySample& t : uav.telemetry) {
    CameraPose pose;
    pose.position = enu.enu_from_geodetic({t.lat_deg, t.lon_deg, enu.reference().alt_m});
    pose.position.z() = t.alt_agl_m;
    pose.enu_from_cam = camera_orientation(t, uav.calibration.body_from_camera);
    const Eigen::Matrix3d g = ground_from_cam(uav.calibration.intrinsics.camera_matrix, pose);
    for (const Eigen::Vector2d& v :
         transform_polygon(g, rectangle(-0.5, -0.5, uav.calibration.intrinsics.width - 0.5,
                                        uav.calibration.intrinsics.height - 0.5))) {
      exif = Eigen::Vector4d(std::min(exif[0], v.x()), std::min(exif[1], v.y()), std::max(exif[2], v.x()),
                             std::max(exif[3], v.y()));
    }
  }
  const Eigen::Vector3d ul =
      enu.enu_from_geodetic({tif->upper_left.y(), tif->upper_left.x(), enu.reference().alt_m});
  const Eigen::Vector3d lr =
      enu.enu_from_geodetic({tif->lower_right.y(), tif->lower_right.x(), enu.reference().alt_m});
  const Eigen::Vector4d map(ul.x(), lr.y(), lr.x(), ul.y());
  std::printf("Brighton: map box E %.1f..%.1f N %.1f..%.1f m; EXIF footprints E %.1f..%.1f N %.1f..%.1f m\n",
              map[0], map[2], map[1], map[3], exif[0], exif[2], exif[1], exif[3]);
  for (int k = 0; k < 4; ++k) EXPECT_LT(std::abs(map[k] - exif[k]), 5.0) << "edge " << k;
}

// The real aphill KLV video: its telemetry slides the view across tens of metres while its pixels
// show one spot. The map follows the images (its frames stay within one or two keyframes instead of
// sliding), and the slide is reported with its size.
TEST(MapDriver, TheAphillVideoDoesNotSlideAndItsTelemetrySlideIsReported) {
  const std::string video = testing::shared_data_dir() + "/klv/aphill_short.ts";
  if (!fs::exists(video)) GTEST_SKIP() << video << " is absent (../shared/data not beside the checkout)";
  testing::TempDir dir("map_aphill");
  ImportOptions io;
  io.progress = false;
  auto imported = import_scene(video, dir.file("scene"), io);
  ASSERT_TRUE(imported.ok()) << imported.status().message();
  auto summary = map_scene(dir.file("scene"), dir.file("map"), quiet_map(Positioning::kGps));
  ASSERT_TRUE(summary.ok()) << summary.status().message();
  EXPECT_GE(summary->source_frames, 40);
  EXPECT_LE(summary->keyframes, 3);
  std::ifstream in(dir.file("map") + "/map.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  std::printf("aphill: %lld keyframes of %lld frames; telemetry slide %.1f m by frame %lld\n",
              static_cast<long long>(summary->keyframes), static_cast<long long>(summary->source_frames),
              j["telemetry_slide"]["m"].get<double>(), j["telemetry_slide"]["frame"].get<long long>());
  EXPECT_GT(j["telemetry_slide"]["m"].get<double>(), 20.0);
  EXPECT_EQ(j["telemetry_slide"]["source"], "uav00");
}

}  // namespace
}  // namespace skystitch
