// A map built frame set by frame set (station/map_session.h).
#include "skystitch/station/map_session.h"

#include <algorithm>
#include <filesystem>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/station/map_files.h"
#include "skystitch/util/memory.h"

namespace skystitch {

namespace fs = std::filesystem;

MapSession::MapSession(MapSources sources, std::string out_dir, const MapSessionOptions& options)
    : sources_(std::move(sources)),
      out_dir_(std::move(out_dir)),
      o_(options),
      enu_(sources_.reference),
      mapper_(
          [&] {
            // The keyframes' pictures and features take a quarter of the map's memory (a third of the
            // tiles' share, where no bound was given), spilled beyond it to OUT_DIR/keyframes.spill
            // (removed at the end).
            MapperOptions mo = options.mapper;
            if (mo.keyframe_store.max_memory_bytes == 0)
              mo.keyframe_store.max_memory_bytes =
                  std::max<int64_t>(4ll << 20, options.tiles.max_memory_bytes / 3);
            if (mo.keyframe_store.spill_dir.empty())
              mo.keyframe_store.spill_dir = (fs::path(out_dir_) / "keyframes.spill").string();
            return mo;
          }(),
          enu_) {}

MapSession::~MapSession() {
  std::error_code ec;
  if (o_.mapper.keyframe_store.spill_dir.empty())
    fs::remove_all(fs::path(out_dir_) / "keyframes.spill", ec);  // the store removed its files
}

Result<std::unique_ptr<MapSession>> MapSession::open(MapSources sources, const std::string& out_dir,
                                                     const MapSessionOptions& options) {
  if (Status s = options.check().status("map"); !s) return s;
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Status::error(out_dir + ": cannot create the output directory: " + ec.message());
  return std::unique_ptr<MapSession>(new MapSession(std::move(sources), out_dir, options));
}

int MapSession::add(const FrameSet& set) {
  ++summary_.instants;
  int added_keyframes = 0;
  for (size_t s = 0; s < set.packets.size() && s < sources_.sources.size(); ++s) {
    if (set.packets[s] == nullptr) continue;
    ++summary_.source_frames;
    FeatureSet features;
    const Stopwatch watch;
    auto in =
        mapper_input(*set.packets[s], static_cast<int>(s), sources_.sources[s].calibration, enu_, &features);
    if (in.ok()) in->terrain = measure_terrain(set.packets[s]->image, features, o_.terrain);
    const MapperStats before = mapper_.stats();
    Result<bool> added = in.ok() ? mapper_.add(*in) : Result<bool>(in.status());
    if (!added.ok()) {
      ++summary_.dropped;
      if (!warned_)
        spdlog::warn("{}: frame {} dropped: {} (later drops are counted)", sources_.sources[s].id,
                     set.packets[s]->frame, added.status().message());
      warned_ = true;
      continue;
    }
    frame_ms_.push_back(watch.elapsed_ms());
    const MapperStats& after = mapper_.stats();
    records_.push_back({in->source, in->frame, in->t_us, mapper_.last_keyframe_of(in->source), *added,
                        in->terrain, frame_ms_.back(), 1e3 * (after.match_s - before.match_s),
                        1e3 * (after.solve_s - before.solve_s),
                        after.solve_view_iterations - before.solve_view_iterations,
                        after.solve_iterations - before.solve_iterations});
    ++summary_.terrain_frames[static_cast<int>(in->terrain.terrain)];
    if (*added && o_.preview) {
      // A loop closed moves keyframes drawn before (the window's, and a loop region's when it is
      // re-solved): the preview is drawn again, at most once per preview_redraw_keyframes.
      const size_t n = mapper_.keyframes().size();
      if (mapper_.stats().loops > preview_loops_ &&
          n >= preview_drawn_at_ + static_cast<size_t>(o_.preview_redraw_keyframes)) {
        redraw_preview();
      } else {
        draw_preview(n - 1, set.packets[s]->image);
      }
    }
    added_keyframes += *added;
    if (*added) fit_keyframe_memory();
  }
  return added_keyframes;
}

// Every keyframe into a new preview where the mapper has it now, from its kept JPEG decoded at
// 1/2, 1/4 or 1/8 of its size (the preview's keyframes are preview_frame_px wide).
void MapSession::redraw_preview() {
  const size_t n = mapper_.keyframes().size();
  // How far the keyframes drawn so far had moved since (preview px).
  double shift = 0.0;
  for (size_t k = 0; k < std::min(n, preview_centres_.size()); ++k)
    if (preview_centres_[k].allFinite())
      shift = std::max(shift, (centre_on_ground(k) - preview_centres_[k]).norm() / preview_gsd_m_);
  summary_.preview_redraw_shift_px = std::max(summary_.preview_redraw_shift_px, shift);
  preview_.reset();
  for (size_t k = 0; k < n; ++k) {
    const MapKeyframe& kf = mapper_.keyframes()[k];
    const int reduce = kf.width >= 8 * o_.preview_frame_px   ? cv::IMREAD_REDUCED_COLOR_8
                       : kf.width >= 4 * o_.preview_frame_px ? cv::IMREAD_REDUCED_COLOR_4
                       : kf.width >= 2 * o_.preview_frame_px ? cv::IMREAD_REDUCED_COLOR_2
                                                             : cv::IMREAD_COLOR;
    cv::Mat image;
    try {
      if (const auto data = mapper_.keyframe_data(k, false)) image = cv::imdecode(data->jpeg, reduce);
    } catch (const cv::Exception&) {
    }
    draw_preview(k, image);
  }
  preview_loops_ = mapper_.stats().loops;
  preview_drawn_at_ = n;
  ++summary_.preview_redraws;
}

// Where the mapper puts keyframe k's image centre on the ground (ENU E, N).
Eigen::Vector2d MapSession::centre_on_ground(size_t k) const {
  const MapKeyframe& kf = mapper_.keyframes()[k];
  const Eigen::Vector3d g =
      mapper_.ground_from_cam(k) * Eigen::Vector3d(0.5 * kf.width, 0.5 * kf.height, 1.0);
  return g.hnormalized();
}

void MapSession::fit_keyframe_memory() {
  const int64_t bound = o_.max_memory_bytes;
  if (bound <= 0) return;
  constexpr int64_t kFloor = 4ll << 20;
  const int64_t beside = resident_bytes() - mapper_.store_stats().resident_bytes;
  const int64_t share = std::max(kFloor, std::min(bound / 4, bound - beside));
  if (share == kFloor && !memory_warned_) {
    memory_warned_ = true;
    spdlog::warn(
        "the program and the map's ties take {} MB of --max-memory {} MB: the keyframes keep {} MB, the "
        "rest spilled",
        beside >> 20, bound >> 20, kFloor >> 20);
  }
  if (Status s = mapper_.set_keyframe_memory(share); !s && !memory_warned_) {
    memory_warned_ = true;
    spdlog::warn("{}: kept in memory", s.message());
  }
}

// Keyframe k into the coarse preview, where the mapper has it now.
void MapSession::draw_preview(size_t k, const cv::Mat& image) {
  const MapKeyframe& kf = mapper_.keyframes()[k];
  if (kf.state == KeyframeState::kUnplaced || image.empty() || kf.width <= 0) return;
  if (!preview_) {
    TileMapOptions to;
    to.max_memory_bytes = 64ll << 20;
    to.seam_cut = false;  // coarse: averaged in
    to.spill_dir = (fs::path(out_dir_) / "preview.spill").string();
    preview_ = std::make_unique<TileMap>(to);
    preview_gsd_m_ =
        mapper_.median_gsd_m() * std::max(1.0, static_cast<double>(kf.width) / o_.preview_frame_px);
  }
  const double scale = std::min(1.0, static_cast<double>(o_.preview_frame_px) / image.cols);
  cv::Mat small;
  cv::resize(image, small, cv::Size(), scale, scale, cv::INTER_AREA);
  Eigen::Matrix3d map_from_ground, cam_from_small = Eigen::Matrix3d::Identity();
  map_from_ground << 1.0 / preview_gsd_m_, 0, 0, 0, -1.0 / preview_gsd_m_, 0, 0, 0, 1;
  cam_from_small(0, 0) = static_cast<double>(kf.width) / small.cols;
  cam_from_small(1, 1) = static_cast<double>(kf.height) / small.rows;
  const Status s = preview_->blend(small, map_from_ground * mapper_.ground_from_cam(k) * cam_from_small);
  if (!s) spdlog::debug("map preview: keyframe {}: {}", k, s.message());
  if (preview_centres_.size() <= k)
    preview_centres_.resize(k + 1, Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN()));
  preview_centres_[k] = centre_on_ground(k);
}

cv::Mat MapSession::preview(int max_px) {
  if (!preview_) return cv::Mat();
  const cv::Rect extent = preview_->extent();
  if (extent.empty()) return cv::Mat();
  cv::Mat colour, weight;
  if (Status s = preview_->render(extent, &colour, &weight); !s) {
    spdlog::warn("map preview: {}", s.message());
    return cv::Mat();
  }
  // Tiles are whole; the picture is what was drawn.
  const cv::Rect drawn = cv::boundingRect(weight > 0);
  if (drawn.empty()) return cv::Mat();
  colour = colour(drawn).clone();
  const double scale = std::min(1.0, static_cast<double>(max_px) / std::max(colour.cols, colour.rows));
  if (scale < 1.0) cv::resize(colour, colour, cv::Size(), scale, scale, cv::INTER_AREA);
  return colour;
}

// Spills the keyframes' pictures (the final solve reads none; the heights read them back) and gives
// the final solve what the frames left of max_memory_bytes; the resident memory it starts from (MB).
double MapSession::bound_final_solve() {
  if (o_.max_memory_bytes <= 0) return resident_mb();
  if (Status s = mapper_.trim_keyframe_memory(0); !s) spdlog::warn("{}: kept in memory", s.message());
  return_free_memory();
  const double held_mb = resident_mb();
  const int64_t left = o_.max_memory_bytes - static_cast<int64_t>(held_mb * 1048576.0);
  if (left < kMemoryFloorBytes)
    spdlog::warn(
        "after the frames the map holds {:.0f} MB of --max-memory {} MB: the final solve takes {} MB",
        held_mb, o_.max_memory_bytes >> 20, kMemoryFloorBytes >> 20);
  const int64_t bound = mapper_.options().graph.max_memory_bytes;
  mapper_.set_solve_memory(std::max<int64_t>(kMemoryFloorBytes, bound > 0 ? std::min(bound, left) : left));
  return held_mb;
}

Result<MapSummary> MapSession::finish(ThreadPool* pool) {
  preview_.reset();
  std::error_code ec;
  fs::remove_all(fs::path(out_dir_) / "preview.spill", ec);
  MapSummary& summary = summary_;
  summary.rss_mb[0] = resident_mb();
  summary.peak_rss_mb = summary.phase_peak_mb[0] = peak_resident_mb();
  summary.tie_mb = static_cast<double>(mapper_.tie_bytes()) / 1048576.0;
  summary.max_memory_bytes = o_.max_memory_bytes;
  summarise_seams_as_built(mapper_, &summary);
  const double held_mb = bound_final_solve();
  reset_peak_resident();
  const PoseGraphReport final_solve = mapper_.finish();
  summary.phase_peak_mb[1] = peak_resident_mb();
  summary.solve_peak_added_mb = std::max(0.0, summary.phase_peak_mb[1] - held_mb);
  summary.solve_views = final_solve.views;
  summary.solve_views_after = final_solve.views_after;
  return_free_memory();
  summary.rss_mb[1] = resident_mb();
  if (summary.solve_views_after > 0) {
    const int64_t all = summary.solve_views + summary.solve_views_after;
    spdlog::warn(
        "the final solve kept within its memory bound ({} MB): the poses were fitted to {:.0f} % of the "
        "points' views ({} of {}), the rest fitted to the solved poses after; about {} MB (--max-memory) "
        "would solve over all",
        mapper_.options().graph.max_memory_bytes >> 20, 100.0 * summary.solve_views / all,
        summary.solve_views, all, (all * kSolveBytesPerView >> 20) + 1);
  }
  summary.rms_px = final_solve.rms_px;
  summary.gsd_m = o_.gsd_m > 0 ? o_.gsd_m : mapper_.median_gsd_m();
  summarise(mapper_, frame_ms_, &summary);
  const MapperStats& ms = mapper_.stats();
  if (ms.telemetry_slide_source >= 0 && ms.telemetry_slide_m > 5.0)
    spdlog::warn(
        "{}: by frame {} its telemetry had moved its view {:.1f} m further than its images did since its "
        "last keyframe: the map follows the images (map.json telemetry_slide)",
        sources_.sources[static_cast<size_t>(ms.telemetry_slide_source)].id, ms.telemetry_slide_frame,
        ms.telemetry_slide_m);
  spdlog::info(
      "{} keyframes of {} frames: {} registered, {} by telemetry, {} unplaced; {} ties ({} pairs refused, {} "
      "against the telemetry), {} loops closed; "
      "final solve {:.2f} px rms in {:.1f} s; seams (median px): along paths {:.2f} ({}), loops {:.2f} ({}), "
      "between sources {:.2f} ({}); before the final solve: along paths {:.2f}, loops {:.2f} (p95 {:.2f}), "
      "between sources {:.2f}",
      summary.keyframes, summary.source_frames, summary.registered, summary.telemetry, summary.unplaced,
      summary.ties, summary.rejected_pairs, summary.contradicting_pairs, summary.loops, summary.rms_px,
      final_solve.seconds, summary.seam_px[0], summary.seam_ties[0], summary.seam_px[1], summary.seam_ties[1],
      summary.seam_px[2], summary.seam_ties[2], summary.built_seam_px[0], summary.built_seam_px[1],
      summary.built_seam_p95_px[1], summary.built_seam_px[2]);
  if (summary.parallax_px[0] > 2.0 * std::max(summary.seam_px[0], 0.1))
    spdlog::info(
        "the ground is not flat: drawn on planes its overlaps would part by {:.1f} px (median, p95 {:.1f}); "
        "{}",
        summary.parallax_px[0], summary.parallax_p95_px[0],
        o_.heights && o_.orthorectify
            ? "the map is drawn over the measured heights"
            : "the map is drawn on planes (no heights): seams are cut where they agree");
  if (summary.terrain_keyframes[0] + summary.terrain_keyframes[1] > 0)
    spdlog::info(
        "terrain: {} homogeneous and {} repetitive keyframes of {} ({} and {} of them not tied to the map); "
        "frames.jsonl, terrain.png",
        summary.terrain_keyframes[0], summary.terrain_keyframes[1], summary.keyframes,
        summary.terrain_fallbacks[0], summary.terrain_fallbacks[1]);
  if (Status s = write_map(mapper_, sources_, out_dir_, o_, records_, &summary, pool); !s) return s;
  summary.seconds = watch_.elapsed_s();
  spdlog::info(
      "wrote {}x{} px at {:.2f} cm/px to {} (EPSG:{}) in {:.1f} s; mapper {:.1f}/{:.1f}/{:.1f} ms per frame "
      "and blend {:.1f}/{:.1f}/{:.1f} ms per keyframe (1-100/-1000/-5000); {} tiles, {} spills, peak {:.0f} "
      "MB",
      summary.width, summary.height, summary.gsd_m * 100, out_dir_, summary.epsg, summary.seconds,
      summary.ms_per_frame[0], summary.ms_per_frame[1], summary.ms_per_frame[2],
      summary.blend_ms_per_keyframe[0], summary.blend_ms_per_keyframe[1], summary.blend_ms_per_keyframe[2],
      summary.tiles, summary.tiles_spilled, summary.peak_tile_bytes / 1048576.0);
  if (summary.seams.cuts > 0)
    spdlog::info(
        "seams: {} keyframes cut in over the map; where their seams run, keyframe and map differ by {:.1f} "
        "grey levels (mean), against {:.1f} over their whole overlaps",
        summary.seams.cuts, summary.seams.seam_difference(), summary.seams.overlap_difference());
  spdlog::info(
      "memory (resident MB): {:.0f} after the frames, {:.0f} after the final solve (which added {:.0f} at "
      "its "
      "peak: {} views in the solve over the poses, {} fitted after it within the bound), {:.0f} with the "
      "heights, {:.0f} composed, {:.0f} written; peak {:.0f} (frames {:.0f}, solve {:.0f}, heights {:.0f}, "
      "compose {:.0f}, write {:.0f}). The ties took {:.0f}; the keyframes' pictures "
      "and features {:.0f} in memory at most of {:.0f} ({} spilled, {} read back)",
      summary.rss_mb[0], summary.rss_mb[1], summary.solve_peak_added_mb, summary.solve_views,
      summary.solve_views_after, summary.rss_mb[2], summary.rss_mb[3], summary.rss_mb[4], summary.peak_rss_mb,
      summary.phase_peak_mb[0], summary.phase_peak_mb[1], summary.phase_peak_mb[2], summary.phase_peak_mb[3],
      summary.phase_peak_mb[4], summary.tie_mb, summary.keyframe_store.peak_resident_bytes / 1048576.0,
      summary.keyframe_store.bytes / 1048576.0, summary.keyframe_store.spilled,
      summary.keyframe_store.reloaded);
  if (o_.max_memory_bytes > 0 && summary.peak_rss_mb * 1048576.0 > static_cast<double>(o_.max_memory_bytes))
    spdlog::warn("the process peaked at {:.0f} MB, over --max-memory {} MB (map.json memory_mb by phase)",
                 summary.peak_rss_mb, o_.max_memory_bytes >> 20);
  return summary;
}

}  // namespace skystitch
