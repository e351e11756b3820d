#include "skystitch/pipeline/offline_stitch.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>

#include <spdlog/spdlog.h>

#include "skystitch/geometry/camera.h"
#include "skystitch/geometry/homography.h"
#include "skystitch/geometry/polygon.h"
#include "skystitch/io/scene.h"
#include "skystitch/io/video.h"
#include "skystitch/util/progress.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

namespace fs = std::filesystem;

bool StitchRunOptions::check() const {
  return uav.check() && station.check() && canvas.check() && threads >= 0 && max_frames >= 0 && crf >= 0 &&
         crf <= 51 && telemetry_hold_s >= 0 && sync_tolerance_ms >= 0;
}

namespace {

nlohmann::json matrix_json(const Eigen::Matrix3d& m) {
  nlohmann::json a = nlohmann::json::array();
  const Eigen::Matrix3d n = normalize_homography(m);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) a.push_back(n(r, c));
  return a;
}

// One UAV's recording: video, telemetry and where the reader stands.
struct Source {
  SceneUav uav;
  std::string video_path, telemetry_path;
  std::vector<TelemetrySample> telemetry;
  std::unique_ptr<VideoReader> reader;
  int64_t next_frame = 0;     // index of the next frame the reader returns (from its timestamp)
  cv::Mat pending;            // a decoded frame whose index is still ahead of the timeline
  int64_t pending_index = -1;
  bool pending_damaged = false;
  int64_t damaged_frames = 0;  // skipped because the decoder concealed errors in them
  bool ended = false;
  size_t cursor = 0;          // telemetry row of the next candidate frame
  int64_t last_good = -1;     // last telemetry row with finite values
  bool warned_hold = false, warned_unusable = false, warned_short = false;
};


}  // namespace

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

cv::Mat stitch_frame_set(const GroundStation& station, const FrameSet& set, TemporalState* temporal,
                         std::set<std::string>* logged, FrameAlignment* alignment) {
  try {
    *alignment = station.estimate(set, temporal);
  } catch (const std::exception& e) {
    if (logged->insert("estimate-failed").second)
      spdlog::error("t={} us: alignment failed ({}); this frame set is composited from its priors (logged once)",
                    set.t_us, e.what());
    *alignment = station.priors_only(set);
    if (temporal != nullptr) *temporal = TemporalState{};  // nothing of this frame set can carry over
  }
  try {
    return station.compose(set, alignment);
  } catch (const std::exception& e) {
    if (logged->insert("compose-failed").second)
      spdlog::error("t={} us: compositing failed ({}); the frame is written black (logged once)", set.t_us, e.what());
    return cv::Mat::zeros(station.canvas().height, station.canvas().width, CV_8UC3);
  }
}

nlohmann::json frame_record(const FrameAlignment& a, const GroundStation& station, const LocalEnu& enu) {
  const Canvas& c = station.canvas();
  nlohmann::json j;
  j["t_us"] = a.t_us;
  nlohmann::json corners = nlohmann::json::array();
  const Eigen::Matrix3d g = c.ground_from_pano();
  const double w = c.width - 0.5, h = c.height - 0.5;
  for (const Eigen::Vector2d& p : {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(w, -0.5), Eigen::Vector2d(w, h),
                                   Eigen::Vector2d(-0.5, h)}) {
    const Eigen::Vector2d en = apply_homography(g, p);
    const Geodetic geo = enu.geodetic_from_enu({en.x(), en.y(), 0.0});
    corners.push_back({{"lat_deg", geo.lat_deg}, {"lon_deg", geo.lon_deg}});
  }
  // E0 / N0 / m_per_px repeat E0_m / N0_m / gsd_m under the names for tools that expect them.
  j["georef"] = {{"E0_m", c.e0_m},       {"N0_m", c.n0_m},       {"gsd_m", c.gsd_m},
                 {"E0", c.e0_m},         {"N0", c.n0_m},         {"m_per_px", c.gsd_m},
                 {"width_px", c.width},  {"height_px", c.height},
                 {"corners", corners},   {"corner_order", "top-left, top-right, bottom-right, bottom-left (outer pixel edges)"}};
  nlohmann::json sources = nlohmann::json::array();
  for (size_t s = 0; s < a.sources.size(); ++s) {
    const SourceResult& r = a.sources[s];
    nlohmann::json o = {{"id", station.sources()[s].id}, {"status", source_state_name(r.state)}, {"frame", r.frame}};
    o["pano_from_cam"] = r.state == SourceState::kMissing ? nlohmann::json(nullptr) : matrix_json(r.pano_from_cam);
    o["prior_pano_from_cam"] = r.prior_valid ? matrix_json(r.prior_pano_from_cam) : nlohmann::json(nullptr);
    o["features"] = r.features;
    if (r.telemetry_held) o["telemetry_held"] = true;
    if (r.state == SourceState::kExtrapolated) o["extrapolated_pano_from_cam"] = matrix_json(r.extrapolated_pano_from_cam);
    if (r.flow_from_frame >= 0) {
      o["flow"] = {{"from_frame", r.flow_from_frame},
                   {"now_from_prev", r.flow_valid ? matrix_json(r.flow_now_from_prev) : nlohmann::json(nullptr)},
                   {"inliers", r.flow_inliers}};
    }
    sources.push_back(o);
  }
  j["sources"] = sources;
  nlohmann::json pairs = nlohmann::json::array();
  for (const PairResult& p : a.pairs) {
    nlohmann::json o = {{"a", station.sources()[p.a].id},
                        {"b", station.sources()[p.b].id},
                        {"inliers", p.inliers},
                        {"rms_px", p.rms_px},
                        {"accepted", p.accepted},
                        {"reason", p.reason},
                        {"matches", p.matches},
                        {"predicted_overlap", p.predicted_overlap},
                        {"tilt_deg", p.tilt_deg},
                        {"refined", p.refined},
                        {"refined_points", p.refined_points},
                        {"predicted", p.predicted},
                        {"search_radius_px", p.search_radius_px},
                        {"coarse_pass", p.coarse_pass},
                        {"comparisons", p.comparisons}};
    if (p.prior_residual_px >= 0) o["prior_residual_px"] = p.prior_residual_px;
    if (!p.refine_note.empty()) o["refine_note"] = p.refine_note;
    o["cam_b_from_cam_a"] = p.inliers > 0 || p.predicted ? matrix_json(p.b_from_a) : nlohmann::json(nullptr);
    pairs.push_back(o);
  }
  j["pairs"] = pairs;
  const TemporalOptions& to = station.options().temporal;
  j["temporal"] = {{"mode", temporal_mode_name(to.mode)}, {"fusion", fusion_method_name(to.fusion)}};
  j["align"] = {{"method", align_method_name(station.options().align.method)},
                {"rms_px", a.align_rms_px},
                {"loops_closed", a.loops_closed}};
  nlohmann::json t = nlohmann::json::object();
  for (const auto& [k, v] : a.timings_ms) t[k] = v;
  j["timings_ms"] = t;
  return j;
}

Result<StitchSummary> stitch_scene(const std::string& scene_dir, const std::string& out_dir,
                                   const StitchRunOptions& o) {
  if (!o.check()) return Status::error("stitch: invalid options");
  auto scene = read_scene(scene_dir);
  if (!scene.ok()) return scene.status();
  if (scene->uavs.empty()) return Status::error(scene_dir + "/scene.json: no UAVs");
  if (scene->uavs.size() > 250) return Status::error(scene_dir + "/scene.json: more than 250 UAVs");

  // Open everything first: a missing or unreadable file stops the run before any output.
  std::vector<Source> sources(scene->uavs.size());
  std::vector<SourceSetup> setups;
  for (size_t s = 0; s < sources.size(); ++s) {
    Source& src = sources[s];
    src.uav = scene->uavs[s];
    if (src.uav.video == "(not rendered)")
      return Status::error(scene_dir + "/scene.json: " + src.uav.id +
                           " has no video (the scene was simulated with --no-video): nothing to stitch");
    src.video_path = SceneInfo::resolve(scene_dir, src.uav.video);
    src.telemetry_path = SceneInfo::resolve(scene_dir, src.uav.telemetry);
    auto calibration = read_calibration(SceneInfo::resolve(scene_dir, src.uav.calibration));
    if (!calibration.ok()) return calibration.status();
    auto telemetry = read_telemetry_csv(src.telemetry_path);
    if (!telemetry.ok()) return telemetry.status();
    src.telemetry = std::move(*telemetry);
    if (src.telemetry.empty()) return Status::error(src.telemetry_path + ": no telemetry rows");
    for (size_t k = 1; k < src.telemetry.size(); ++k) {
      if (src.telemetry[k].t_us <= src.telemetry[k - 1].t_us)
        return Status::error(src.telemetry_path + ": row " + std::to_string(k + 2) +
                             ": t_us does not increase (capture times must be strictly increasing)");
    }
    auto reader = VideoReader::open(src.video_path);
    if (!reader.ok()) return reader.status();
    src.reader = std::move(*reader);
    if (src.reader->width() != calibration->intrinsics.width || src.reader->height() != calibration->intrinsics.height)
      return Status::error(src.video_path + ": frames are " + std::to_string(src.reader->width()) + "x" +
                           std::to_string(src.reader->height()) + " but the calibration says " +
                           std::to_string(calibration->intrinsics.width) + "x" +
                           std::to_string(calibration->intrinsics.height));
    if (calibration->intrinsics.has_distortion())
      spdlog::warn("{}: lens distortion is not corrected yet; alignment assumes a pinhole", src.uav.id);
    setups.push_back({src.uav.id, *calibration});
  }

  // Canvas: the ground every source's footprint covers over the whole recording.
  const LocalEnu enu(scene->reference);
  std::vector<std::vector<TelemetrySample>> rows;
  for (const Source& src : sources) rows.push_back(src.telemetry);
  auto canvas_or = telemetry_canvas(enu, setups, rows, o.canvas);
  if (!canvas_or.ok()) return Status::error(scene_dir + ": " + canvas_or.status().message());
  const Canvas canvas = *canvas_or;

  // Timeline: one output frame per nominal period, from the median first capture time to the median
  // last (UAV clocks differ by milliseconds; the median keeps every source within half a period).
  const double fps = scene->fps > 0 ? scene->fps : 20.0;
  const int64_t period_us = static_cast<int64_t>(std::llround(1e6 / fps));
  std::vector<double> firsts, lasts;
  for (const Source& s : sources) {
    firsts.push_back(static_cast<double>(s.telemetry.front().t_us));
    lasts.push_back(static_cast<double>(s.telemetry.back().t_us));
  }
  const int64_t t_first = static_cast<int64_t>(median(firsts));
  const int64_t t_last = static_cast<int64_t>(median(lasts));
  int64_t ticks = std::max<int64_t>(1, (t_last - t_first + period_us / 2) / period_us + 1);
  if (o.max_frames > 0) ticks = std::min(ticks, o.max_frames);

  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Status::error(out_dir + ": cannot create the output directory: " + ec.message());
  const std::string video_path = (fs::path(out_dir) / "panorama.mp4").string();
  const std::string jsonl_path = (fs::path(out_dir) / "frames.jsonl").string();
  VideoWriterOptions vo;
  vo.fps = std::max(1, static_cast<int>(std::lround(fps)));
  vo.crf = o.crf;
  vo.preset = o.preset;
  vo.gop = vo.fps;
  vo.threads = 0;
  auto writer = VideoWriter::open(video_path, canvas.width, canvas.height, vo);
  if (!writer.ok()) return writer.status();
  std::ofstream jsonl(jsonl_path, std::ios::trunc);
  if (!jsonl) return Status::error(jsonl_path + ": cannot write");

  ThreadPool pool(o.threads > 0 ? static_cast<size_t>(o.threads) : 0);
  const GroundStation station(setups, scene->reference, canvas, o.station, &pool);
  UavNodeOptions uav_options = o.uav;
  const TemporalMode mode = o.station.temporal.mode;
  if (mode != TemporalMode::kStitching) uav_options.compute_flow = true;  // the temporal stage needs the flow
  std::vector<UavNode> nodes(sources.size(), UavNode(uav_options));  // one per UAV, as in the air
  TemporalState temporal;
  spdlog::info("stitching {} UAVs, {} frames onto a {}x{} canvas at {:.2f} cm/px (E0 {:.1f} m, N0 {:.1f} m); temporal "
               "stage: {}{}",
               sources.size(), ticks, canvas.width, canvas.height, canvas.gsd_m * 100, canvas.e0_m, canvas.n0_m,
               temporal_mode_name(mode),
               mode == TemporalMode::kFused ? std::string(" (") + fusion_method_name(o.station.temporal.fusion) + ")"
                                            : std::string());

  StitchSummary summary;
  Stopwatch watch;
  ProgressBar bar("stitch", ticks, "frames", o.progress);
  std::vector<FramePacket> packets(sources.size());
  std::map<std::string, int64_t> rejections;   // reason -> count
  std::set<std::string> logged;                // "once" messages already printed
  std::map<std::string, std::vector<double>> timings;
  const int64_t hold_us = static_cast<int64_t>(o.telemetry_hold_s * 1e6);
  const int64_t tolerance_us =
      o.sync_tolerance_ms > 0 ? static_cast<int64_t>(o.sync_tolerance_ms * 1000.0) : period_us / 2;

  for (int64_t tick = 0; tick < ticks; ++tick) {
    if (o.cancel != nullptr && o.cancel->load()) {
      summary.cancelled = true;
      break;
    }
    const int64_t t = t_first + tick * period_us;
    FrameSet set;
    set.t_us = t;
    set.index = tick;
    set.packets.assign(sources.size(), nullptr);
    std::vector<char> present(sources.size(), 0);
    double decode_ms = 0;
    {
      ScopedTimer timer(&decode_ms);
      pool.parallel_for(sources.size(), [&](size_t s) {
        Source& src = sources[s];
        // The telemetry row whose capture time is nearest t, within the synchronisation tolerance.
        while (src.cursor + 1 < src.telemetry.size() &&
               std::llabs(src.telemetry[src.cursor + 1].t_us - t) <= std::llabs(src.telemetry[src.cursor].t_us - t))
          ++src.cursor;
        const TelemetrySample& row = src.telemetry[src.cursor];
        if (std::llabs(row.t_us - t) > tolerance_us) return;
        if (row.frame == packets[s].frame && packets[s].frame >= 0) return;  // already shown at the previous instant
        const int64_t frame = row.frame;
        // Advance the decoder to that frame. Frames are identified by their timestamps, so a frame lost
        // to corruption leaves this one missing instead of shifting every later frame.
        cv::Mat image;
        while (true) {
          if (src.pending_index < 0) {
            if (src.ended) break;
            int64_t index = -1;
            if (!src.reader->read(&src.pending, &index, &src.pending_damaged)) {
              src.ended = true;
              break;
            }
            src.pending_index = index;
            src.next_frame = index + 1;
          }
          if (src.pending_index > frame) break;  // the wanted frame was lost: keep this one for later
          if (src.pending_index == frame) {
            if (src.pending_damaged) {
              ++src.damaged_frames;  // concealed decoding errors: pixels may be displaced, so skip it
            } else {
              image = src.pending;
            }
            src.pending_index = -1;
            src.pending = cv::Mat();
            break;
          }
          src.pending_index = -1;
          src.pending = cv::Mat();
          if (!image.empty()) break;
        }
        if (image.empty()) return;
        TelemetrySample tel = row;
        bool held = false;
        if (tel.is_finite()) {
          src.last_good = static_cast<int64_t>(src.cursor);
        } else if (src.last_good >= 0 && row.t_us - src.telemetry[src.last_good].t_us <= hold_us) {
          const TelemetrySample& good = src.telemetry[src.last_good];
          tel.lat_deg = good.lat_deg, tel.lon_deg = good.lon_deg, tel.alt_agl_m = good.alt_agl_m;
          tel.attitude = good.attitude;
          held = true;
        }
        try {
          packets[s] = nodes[s].process(frame, image, tel);
        } catch (const std::exception& e) {
          spdlog::error("{}: frame {}: feature extraction failed ({}); the frame is skipped", src.uav.id, frame,
                        e.what());
          return;
        }
        packets[s].telemetry_held = held;
        present[s] = 1;
      });
    }
    set.held.assign(sources.size(), nullptr);
    for (size_t s = 0; s < sources.size(); ++s)
      if (!present[s] && packets[s].frame >= 0) set.held[s] = &packets[s];  // its last frame, for extrapolation
    for (size_t s = 0; s < sources.size(); ++s) {
      Source& src = sources[s];
      if (src.damaged_frames > 0 && logged.insert("damaged:" + src.uav.id).second)
        spdlog::warn("{}: {}: corrupt video data; frames decoded with concealed errors are skipped until the next "
                     "key frame (counted in the summary)",
                     src.uav.id, src.video_path);
      if (present[s]) {
        set.packets[s] = &packets[s];
        ++summary.source_frames;
        if (packets[s].telemetry_held && !src.warned_hold) {
          spdlog::warn("{}: {} row {}: telemetry not finite; holding the row of {:.0f} ms before (logged once)",
                       src.uav.id, src.telemetry_path, src.cursor + 2,
                       (src.telemetry[src.cursor].t_us - src.telemetry[src.last_good].t_us) / 1000.0);
          src.warned_hold = true;
        }
        if (!packets[s].telemetry.is_finite() && !src.warned_unusable) {
          spdlog::warn("{}: {} row {}: telemetry not finite and no recent good row: frame placed by its pairs only, "
                       "or skipped (logged once)",
                       src.uav.id, src.telemetry_path, src.cursor + 2);
          src.warned_unusable = true;
        }
      } else if (src.ended && !src.warned_short && src.next_frame < static_cast<int64_t>(src.telemetry.size())) {
        spdlog::warn("{}: {} ended after {} frames but its telemetry has {} rows: later frames are missing",
                     src.uav.id, src.video_path, src.next_frame, src.telemetry.size());
        src.warned_short = true;
      } else if (!src.ended && !src.warned_short && t > src.telemetry.back().t_us + period_us / 2) {
        spdlog::warn("{}: {} has {} rows; video frames after frame {} have no capture time and are skipped",
                     src.uav.id, src.telemetry_path, src.telemetry.size(), src.telemetry.back().frame);
        src.warned_short = true;
      }
    }

    FrameAlignment alignment;
    const cv::Mat pano = stitch_frame_set(station, set, mode == TemporalMode::kStitching ? nullptr : &temporal, &logged,
                                          &alignment);
    double encode_ms = 0;
    {
      ScopedTimer timer(&encode_ms);
      if (Status st = (*writer)->write(pano); !st) return st;
    }
    alignment.timings_ms["encode"] = encode_ms;
    alignment.timings_ms["decode_and_features"] = decode_ms;
    jsonl << frame_record(alignment, station, enu).dump() << '\n';
    jsonl.flush();
    if (!jsonl) return Status::error(jsonl_path + ": write failed (disk full?)");

    for (size_t s = 0; s < sources.size(); ++s) {
      const SourceState st = alignment.sources[s].state;
      if (st == SourceState::kStitched) ++summary.stitched;
      if (st == SourceState::kPredicted) ++summary.predicted;
      if (st == SourceState::kExtrapolated) {
        ++summary.extrapolated;
        if (logged.insert("extrapolated:" + sources[s].uav.id).second)
          spdlog::info("{}: no frame within {:.1f} ms of t={} us: its last frame is shown, extrapolated (--late drop "
                       "leaves it out; logged once per source)",
                       sources[s].uav.id, tolerance_us / 1000.0, t);
      }
      if (st == SourceState::kPrior) {
        ++summary.prior;
        if (logged.insert("prior:" + sources[s].uav.id).second)
          spdlog::info("{}: no accepted pair at t={} us: composited from its telemetry prior (logged once per source)",
                       sources[s].uav.id, t);
      }
      if (st == SourceState::kMissing) ++summary.missing;
    }
    std::vector<double> radii;
    for (const PairResult& p : alignment.pairs) {
      radii.push_back(p.search_radius_px);
      summary.predicted_pairs += p.predicted;
      ++summary.pairs;
      if (p.accepted) {
        ++summary.accepted;
        continue;
      }
      ++rejections[p.reason];
      if (logged.insert("reason:" + p.reason).second)
        spdlog::info("pair {}-{} dropped: {} ({} matches, {} inliers{}); later drops for this reason are counted in "
                     "the summary",
                     sources[p.a].uav.id, sources[p.b].uav.id, p.reason, p.matches, p.inliers,
                     p.reason == "tilt" ? fmt::format(", tilt {:.1f} deg", p.tilt_deg) : std::string());
    }
    if (alignment.pairs.empty() && logged.insert("no-pairs").second)
      spdlog::info("t={} us: no two sources' footprints overlap by {:.0f}%: every source is prior-only", t,
                   o.station.min_pair_overlap * 100);
    if (!radii.empty() && !logged.count("radius-shrunk")) {
      const double r = median(radii);
      if (r < o.station.match.radius_px && logged.insert("radius-shrunk").second)
        spdlog::info("t={} us (frame set {}): drift compensation has shrunk the median search radius to {:.0f} px", t,
                     tick, r);
    }
    for (const auto& [k, v] : alignment.timings_ms) timings[k].push_back(v);
    ++summary.frames;
    bar.advance();
  }
  bar.finish();
  if (Status st = (*writer)->close(); !st) return st;
  summary.seconds = watch.elapsed_s();
  spdlog::info("wrote {} frames to {} in {:.1f} s ({:.2f} frames/s): sources stitched {}, predicted {}, extrapolated {}, "
               "prior-only {}, missing {}; pairs accepted {}/{}, predicted {}",
               summary.frames, out_dir, summary.seconds, summary.frames / std::max(1e-9, summary.seconds),
               summary.stitched, summary.predicted, summary.extrapolated, summary.prior, summary.missing,
               summary.accepted, summary.pairs, summary.predicted_pairs);
  for (const auto& [reason, count] : rejections) spdlog::info("  pairs dropped for {}: {}", reason, count);
  for (const Source& src : sources)
    if (src.damaged_frames > 0) spdlog::info("  {}: {} damaged frames skipped", src.uav.id, src.damaged_frames);
  std::string line;
  for (const auto& [k, v] : timings) {
    char buf[96];
    std::snprintf(buf, sizeof(buf), " %s %.1f", k.c_str(), median(v));
    line += buf;
  }
  spdlog::info("median stage times (ms):{}", line);
  return summary;
}

}  // namespace skystitch
