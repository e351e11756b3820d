// The map that accumulates from frame sets (issue 15), shared by `skystitch map` (offline/map_driver.h)
// and `skystitch ground --map` (live/map_sink.h): a mapper (map/mapper.h) fed frame set by frame set,
// then the map's files: OUT_DIR/map.tif (Cloud-Optimized GeoTIFF with alpha), map.png (a preview),
// xyz/ (web tiles), footprints.geojson, the height map (heights.tif fused, heights_ranger.tif,
// heights_parallax.tif: Float32 COGs; heights.png with a legend), frames.jsonl (every frame's
// terrain class and how it was placed), overlaps.jsonl (every tie's seam and parallax), terrain.png
// (the classes on the map) and map.json (every keyframe's placement and the run's figures).
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "skystitch/map/map_export.h"
#include "skystitch/map/mapper.h"
#include "skystitch/map/tile_map.h"
#include "skystitch/station/frame_packet.h"
#include "skystitch/station/map_sources.h"
#include "skystitch/station/map_terrain.h"
#include "skystitch/util/options.h"
#include "skystitch/util/status.h"
#include "skystitch/util/thread_pool.h"
#include "skystitch/util/timer.h"

namespace skystitch {

// The least memory the final solve, the tiles and GDAL's cache each keep under --max-memory, however
// little the rest of the process leaves them.
inline constexpr int64_t kMemoryFloorBytes = 16ll << 20;

struct MapSessionOptions {
  MapperOptions mapper;
  TileMapOptions tiles;  // spill_dir empty: OUT_DIR/tiles.spill, removed at the end
  // The process's memory the map keeps within (0: only the shares set in mapper and tiles). What the
  // program and the mapper's ties hold is counted as it grows; of the rest, the keyframes' pictures
  // and features take at most a quarter of the bound, the final solve and then the tiles (beside
  // GDAL's cache, an eighth) what is left in their phase. Each keeps a floor (4, 16 and 16 MB) where
  // too little is left, which is warned.
  int64_t max_memory_bytes = 0;
  double gsd_m = 0.0;    // map pixel size; 0: the keyframes' median at their centres
  MapCrs crs = MapCrs::kUtm;
  bool geotiff = true;
  bool xyz_tiles = true;     // OUT_DIR/xyz: the XYZ tile folder (map_export.h)
  bool heights = true;       // the height rasters (heights*.tif, heights.png)
  bool orthorectify = true;  // keyframes drawn over the fused heights (else each on its own plane)
  HeightMapOptions height_map;
  TerrainOptions terrain;                // each frame's ground kind (frames.jsonl, terrain.png)
  int preview_max_px = 4096;             // the preview's longer side at most
  int64_t max_map_pixels = 400'000'000;  // a larger map is refused (choose a coarser --gsd)
  int threads = 0;                       // 0: one per core
  bool preview = false;                  // keep MapSession::preview (the live map's)
  int preview_frame_px = 256;            // a keyframe's width in MapSession::preview
  int preview_redraw_keyframes = 20;     // keyframes at least between redraws of it after loops
  OptionProblems check() const;
};

struct MapSummary {
  // This process's resident memory (MB) after the frames, the final solve, the heights, the
  // composition and the rasters, and its peak (util/memory.h).
  double rss_mb[5] = {0, 0, 0, 0, 0};
  double peak_rss_mb = 0.0;
  double phase_peak_mb[5] = {0, 0, 0, 0, 0};  // the peak within each of those phases
  // The final solve (pose_graph.h): what it added to the resident memory at its peak (MB), the views
  // of points in its solve over the poses and those its memory bound left to the fit after it.
  double solve_peak_added_mb = 0.0;
  // What the mapper holds after the frames: its ties (MB), and its keyframes' pictures and features
  // (in memory up to their share of the bound, the rest spilled: map/keyframe_store.h).
  double tie_mb = 0.0;
  KeyframeStoreStats keyframe_store;
  int64_t max_memory_bytes = 0;  // MapSessionOptions::max_memory_bytes (0: none)
  int64_t solve_views = 0, solve_views_after = 0;
  int64_t instants = 0, source_frames = 0;
  int64_t keyframes = 0, registered = 0, telemetry = 0, unplaced = 0;
  int64_t ties = 0, loops = 0, dropped = 0;
  int64_t rejected_pairs = 0, contradicting_pairs = 0;  // pairs not tied; of them, against the telemetry
  double rms_px = 0.0;                                  // of the final solve
  double gsd_m = 0.0;
  int width = 0, height = 0;  // of the map in its own pixels
  int epsg = 0;
  double seconds = 0.0;
  // Mean mapper time per frame (ms: keyframe choice, matching, solves) over frames 1-100, 101-1000
  // and 1001-5000 (0: none there), and the mean time to decode and blend a keyframe into the tiles
  // over keyframes in the same ranges: a cost per frame that does not grow with the map.
  double ms_per_frame[3] = {0, 0, 0};
  double blend_ms_per_keyframe[3] = {0, 0, 0};
  int64_t whole_solves = 0;
  int64_t relaxations = 0;  // every keyframe solved together while mapping (MapperOptions::relax_growth)
  double relax_s = 0.0;
  // Where the map's seams meet (Mapper::tie_residual_px), median over the ties of each kind, and
  // how many there are: along a path, loops closed, between sources (px; 0 where none).
  double seam_px[3] = {0, 0, 0};
  // The same before the final solve: the seams as the map was built and shown live (median and p95
  // over the ties of each kind; px). Where these grow and the final ones do not, the incremental
  // solves left the map strained.
  double built_seam_px[3] = {0, 0, 0}, built_seam_p95_px[3] = {0, 0, 0};
  // The overlaps' parallax: the same residual with each keyframe drawn on its own plane, as a map
  // without heights would draw it (median and p95 over the ties of each kind; px).
  double parallax_px[3] = {0, 0, 0}, parallax_p95_px[3] = {0, 0, 0};
  int64_t seam_ties[3] = {0, 0, 0};
  XyzTilesReport xyz;  // the XYZ tile folder's zooms and tiles (none written: 0 tiles)
  SeamCutStats seams;  // of the keyframes cut in (tile_map.h, seam_cut.h)
  int64_t preview_redraws = 0;           // of MapSession::preview, after loops
  double preview_redraw_shift_px = 0.0;  // the most a redraw moved a keyframe drawn before (its px)
  int64_t tiles = 0, tiles_spilled = 0;
  int64_t peak_tile_bytes = 0;
  // The height map (height_map.h): samples of each source, cells with a height, the readings the
  // parallax contradicts, and how far apart the two are at the readings (m).
  int64_t range_samples = 0, parallax_samples = 0, height_cells = 0, ranger_flagged = 0;
  int64_t tie_points = 0;         // of parallax_samples, the ties' own (the rest tracked densely)
  int64_t parallax_outliers = 0;  // of parallax_samples, left out: their neighbours contradict them
  double parallax_shift_m = 0.0, ranger_vs_parallax_median_m = 0.0, ranger_vs_parallax_p95_m = 0.0;
  double height_gsd_m = 0.0;
  bool orthorectified = false;  // the keyframes were drawn over the heights
  // Frames and keyframes of each terrain class (TerrainClass order), and the keyframes of each that
  // no tie placed (their telemetry did, or nothing).
  int64_t terrain_frames[3] = {0, 0, 0}, terrain_keyframes[3] = {0, 0, 0}, terrain_fallbacks[3] = {0, 0, 0};
  bool cancelled = false;
};

// One map built from frame sets as they come (offline, a recorded scene's; live, the ground
// station's: live/map_sink.h), then written to its directory. One thread feeds and finishes it.
class MapSession {
 public:
  // Creates out_dir (an error where it cannot).
  static Result<std::unique_ptr<MapSession>> open(MapSources sources, const std::string& out_dir,
                                                  const MapSessionOptions& options);
  ~MapSession();
  // Every packet of the set to the mapper (a packet it refuses is counted, the first logged); how
  // many became keyframes.
  int add(const FrameSet& set);
  // The map so far, coarse (every keyframe blended where it was placed when it came, about
  // preview_frame_px wide; drawn again where the keyframes are now after loops closed), at most
  // max_px on its longer side; BGR, empty before the first keyframe.
  cv::Mat preview(int max_px = 1600);
  int64_t keyframes() const { return static_cast<int64_t>(mapper_.keyframes().size()); }
  // The final solve and every file of the map; the summary (logged).
  Result<MapSummary> finish(ThreadPool* pool);

 private:
  MapSession(MapSources sources, std::string out_dir, const MapSessionOptions& options);
  // The keyframes' bound from what the rest of the process holds now (max_memory_bytes).
  void fit_keyframe_memory();
  double bound_final_solve();
  void draw_preview(size_t k, const cv::Mat& image);
  void redraw_preview();
  Eigen::Vector2d centre_on_ground(size_t k) const;

  MapSources sources_;
  std::string out_dir_;
  MapSessionOptions o_;
  LocalEnu enu_;
  Mapper mapper_;
  MapSummary summary_;
  std::vector<double> frame_ms_;
  std::vector<MapFrameRecord> records_;
  bool warned_ = false, memory_warned_ = false;
  std::unique_ptr<TileMap> preview_;
  double preview_gsd_m_ = 0.0;
  int64_t preview_loops_ = 0;                     // the mapper's loops when the preview was last drawn whole
  size_t preview_drawn_at_ = 0;                   // keyframes then
  std::vector<Eigen::Vector2d> preview_centres_;  // where each keyframe's centre was drawn (ENU; NaN: not)
  Stopwatch watch_;
};

}  // namespace skystitch
