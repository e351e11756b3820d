#include "skystitch/exe/map_command.h"

#include <cstdio>

#include "skystitch/eval/map_eval.h"
#include "skystitch/exe/cancel_on_signal.h"
#include "skystitch/exe/cli_options.h"
#include "skystitch/exe/stitch_command.h"

namespace skystitch {

namespace {

using CLI::Range;

// "512M", "2G", "300000K" or a plain byte count; 0 on a malformed size.
int64_t parse_bytes(const std::string& text) {
  if (text.empty()) return 0;
  size_t used = 0;
  double v = 0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    return 0;
  }
  const std::string unit = text.substr(used);
  double scale = 1;
  if (unit == "K" || unit == "k")
    scale = 1024.0;
  else if (unit == "M" || unit == "m")
    scale = 1024.0 * 1024;
  else if (unit == "G" || unit == "g")
    scale = 1024.0 * 1024 * 1024;
  else if (!unit.empty())
    return 0;
  return v > 0 ? static_cast<int64_t>(v * scale) : 0;
}

void add_mapper_options(CLI::App* sub, MapperOptions& m) {
  auto* g = sub->add_option_group("Mapping");
  add_enum_option(
      g, "--positioning", m.positioning, kPositioningNames,
      "'gps' (GPS, altitude and attitude), 'gps-denied' (altitude and attitude; GPS only where the map "
      "starts) or 'images' (no telemetry: the map up to scale and rotation) (name)");
  g->add_option(
       "--keyframe-overlap", m.keyframe_overlap,
       "A frame becomes a keyframe when it shares less than this with its source's last one (fraction)")
      ->check(Range(0.05, 0.99))
      ->capture_default_str();
  g->add_option("--window", m.window, "Newest keyframes the incremental solve moves (count)")
      ->check(Range(2, 1000))
      ->capture_default_str();
  g->add_option(
       "--solve-iterations", m.incremental_iterations,
       "Iterations at most of each incremental solve (the window's, a loop region's); the final solve "
       "takes up to 100 (count)")
      ->check(Range(1, 1000))
      ->capture_default_str();
  g->add_option("--solve-tolerance", m.incremental_tolerance,
                "An incremental solve stops once an iteration lowers its cost by less than this share; the "
                "final solve's is 1e-6 (fraction)")
      ->check(Range(1e-12, 1.0))
      ->capture_default_str();
  g->add_option("--relax-growth", m.relax_growth,
                "Every keyframe is solved together from 64 keyframes on, again each time the map has grown "
                "by this factor; 0 = only at the end (factor)")
      ->check(Range(0.0, 100.0))
      ->capture_default_str();
  g->add_option("--map-neighbours", m.map_neighbours,
                "Earlier overlapping keyframes each keyframe is matched with, beyond its predecessor (count)")
      ->check(Range(0, 64))
      ->capture_default_str();
  g->add_option("--carried-points", m.max_carried_per_tie,
                "Points of the older keyframe's other ties found again in the newer one, kept per pair; 0 = "
                "all (count)")
      ->check(Range(0, 100000))
      ->capture_default_str();
  g->add_option("--min-inliers", m.min_inliers, "RANSAC inliers a pair needs (count)")
      ->check(Range(8, 100000))
      ->capture_default_str();
  g->add_option("--gps-sigma", m.gps_sigma_m, "How far the GPS may put a camera (m)")
      ->check(Range(0.01, 1000.0))
      ->capture_default_str();
  g->add_option("--altitude-sigma", m.altitude_sigma_m, "How far the reported altitude may be off (m)")
      ->check(Range(0.01, 1000.0))
      ->capture_default_str();
  g->add_option("--tilt-sigma", m.tilt_sigma_deg,
                "How far the reported roll and pitch of the camera may be off (deg)")
      ->check(Range(0.01, 90.0))
      ->capture_default_str();
  g->add_option("--yaw-sigma", m.yaw_sigma_deg, "How far the reported heading of the camera may be off (deg)")
      ->check(Range(0.01, 180.0))
      ->capture_default_str();
  g->add_option("--relief", m.graph.relief_sigma_m, "How far the ground may rise or fall from its mean (m)")
      ->check(Range(0.01, 1000.0))
      ->capture_default_str();
  g->add_option("--assumed-altitude", m.assumed_altitude_m,
                "Positioning 'images': the first camera's height, which sets the map's scale (m)")
      ->check(Range(0.1, 1e5))
      ->capture_default_str();
}

}  // namespace

CLI::App* add_map_command(CLI::App& app, MapCommandArgs& a) {
  CLI::App* sub = app.add_subcommand(
      "map",
      "Build one georeferenced map from a recorded scene of UAVs flying paths: "
      "OUT_DIR/map.tif (Cloud-Optimized "
      "GeoTIFF with alpha), map.png (preview), xyz/ (XYZ web tiles), footprints.geojson, heights.tif (with "
      "heights_ranger.tif, heights_parallax.tif and heights.png), frames.jsonl, overlaps.jsonl, terrain.png "
      "and map.json.");
  MapRunOptions& o = a.options;
  sub->add_option("SCENE_DIR", a.scene_dir, "Scene directory holding scene.json (path)")->required();
  sub->add_option("--out", a.out_dir, "Output directory; its map files are replaced (path)")->required();
  sub->add_option("--frames", o.frames.max_frames, "Instants to read, 0 = all (count)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--gsd", o.gsd_m, "Map pixel size, 0 = the keyframes' median (m)")
      ->check(Range(0.0, 1000.0))
      ->capture_default_str();
  add_enum_option(sub, "--crs", o.crs, kMapCrsNames,
                  "The GeoTIFF's system: 'utm' (the reference's zone) or 'wgs84' (EPSG:4326) (name)");
  sub->add_option(
         "--max-memory", a.max_memory,
         "The process's memory, e.g. 512M or 2G. What the program and the map's ties hold is counted; "
         "the keyframes' pictures and features take at most a quarter, then the final solve and the tiles "
         "what is left (older tiles and keyframes spilled to disk; the solve fits a share of each tie's "
         "points with the poses) (bytes)")
      ->capture_default_str();
  sub->add_flag(
      "--no-xyz", [&o](int64_t) { o.xyz_tiles = false; }, "Write no XYZ tile folder (OUT_DIR/xyz) (flag)");
  sub->add_flag(
      "--no-seam-cut", [&o](int64_t) { o.tiles.seam_cut = false; },
      "Average each keyframe into the map instead of cutting it in along a seam through where it agrees with "
      "the map (flag)");
  sub->add_option("--tile", o.tiles.tile_px, "Side of a map tile (px)")
      ->check(Range(16, 8192))
      ->capture_default_str();
  sub->add_option("--threads", o.threads, "Worker threads, 0 = one per core (count)")
      ->check(Range(0, 256))
      ->capture_default_str();
  auto* h = sub->add_option_group("Heights", "The height map from the rangefinder and the images' parallax");
  h->add_flag(
      "--no-heights", [&o](int64_t) { o.heights = false; }, "Write no height rasters (flag)");
  h->add_option("--height-gsd", o.height_map.gsd_m, "Cell size of the height rasters (m)")
      ->check(Range(0.001, 1000.0))
      ->capture_default_str();
  h->add_option("--ranger-radius", o.height_map.ranger_radius_m,
                "How far a rangefinder reading's height reaches in the raster (m)")
      ->check(Range(0.001, 1000.0))
      ->capture_default_str();
  h->add_option("--parallax-radius", o.height_map.parallax_radius_m,
                "How far a triangulated ground point's height reaches in the raster (m)")
      ->check(Range(0.001, 1000.0))
      ->capture_default_str();
  h->add_option(
       "--dense-points", o.height_map.dense_points,
       "Corners tracked between each pair of tied keyframes for the parallax heights, 0 = the ties' matches "
       "only (count)")
      ->check(Range(0, 100000))
      ->capture_default_str();
  h->add_option("--point-outlier", o.height_map.point_outlier_m,
                "A triangulated point this far from the plane through its neighbours is left out (m)")
      ->check(Range(0.001, 1000.0))
      ->capture_default_str();
  h->add_option("--ranger-outlier", o.height_map.outlier_m,
                "A reading this far from the images' height is flagged and left out of the fusion (m)")
      ->check(Range(0.001, 1000.0))
      ->capture_default_str();
  sub->add_flag("--quiet", a.quiet, "No progress bar (flag)");
  sub->add_flag("--eval", a.eval, "Afterwards measure the map against a simulated scene's truth (flag)");
  add_uav_feature_options(sub, &o.frames.uav);
  add_mapper_options(sub, o.mapper);
  return sub;
}

int run_map_command(MapCommandArgs& a) {
  MapRunOptions& o = a.options;
  o.progress = !a.quiet;
  const int64_t bound = parse_bytes(a.max_memory);
  o.tiles.max_memory_bytes = bound - bound / 4;
  o.mapper.keyframe_store.max_memory_bytes = bound / 4;
  o.mapper.graph.max_memory_bytes = o.tiles.max_memory_bytes;  // the final solve's bound, in its own phase
  o.max_memory_bytes = bound;  // the whole process: the shares above narrow to what is left in each phase
  if (bound <= 0) {
    std::fprintf(stderr, "skystitch map: error: --max-memory '%s' is not a size such as 512M or 2G\n",
                 a.max_memory.c_str());
    return 2;
  }
  if (const OptionProblems p = o.check(); !p) return report_option_problems("map", p);
  auto summary = [&] {
    const CancelOnSignal cancel({SIGINT});
    o.cancel = cancel.cancelled();
    return map_scene(a.scene_dir, a.out_dir, o);
  }();
  if (!summary.ok()) {
    std::fprintf(stderr, "skystitch map: error: %s\n", summary.status().message().c_str());
    return 1;
  }
  if (a.eval) return print_map_eval(a.scene_dir, a.out_dir);
  return summary->cancelled ? 130 : 0;
}

}  // namespace skystitch
