#include "skystitch/pipeline/uav_stream.h"

#include <chrono>
#include <cmath>
#include <thread>

#include <spdlog/spdlog.h>

#include "skystitch/io/scene.h"
#include "skystitch/io/video.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/pipeline/uav_link.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/util/progress.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

Result<UavSource> scene_uav_source(const std::string& scene_dir, const std::string& uav_id) {
  auto scene = read_scene(scene_dir);
  if (!scene.ok()) return scene.status();
  const SceneUav* uav = nullptr;
  for (const SceneUav& u : scene->uavs)
    if (u.id == uav_id) uav = &u;
  if (uav == nullptr) {
    std::string ids;
    for (const SceneUav& u : scene->uavs) ids += (ids.empty() ? "" : ", ") + u.id;
    return Status::error(scene_dir + "/scene.json: no UAV '" + uav_id + "' (it has: " + ids + ")");
  }
  if (uav->video == "(not rendered)") return Status::error(scene_dir + ": " + uav_id + " has no video (--no-video scene)");
  UavSource src;
  src.id = uav_id;
  src.video = SceneInfo::resolve(scene_dir, uav->video);
  src.telemetry = SceneInfo::resolve(scene_dir, uav->telemetry);
  src.calibration = SceneInfo::resolve(scene_dir, uav->calibration);
  src.ground_alt_m = scene->reference.alt_m;
  src.fps = scene->fps > 0 ? scene->fps : 20.0;
  return src;
}

Result<UavStreamSummary> stream_uav(const std::string& scene_dir, const std::string& uav_id, const std::string& target,
                                    const UavStreamOptions& o) {
  auto src = scene_uav_source(scene_dir, uav_id);
  if (!src.ok()) return src.status();
  return stream_uav(*src, target, o);
}

Result<UavStreamSummary> stream_uav(const UavSource& src, const std::string& target, const UavStreamOptions& o) {
  if (!o.check()) return Status::error("uav: invalid options");
  if (!(src.fps > 0)) return Status::error("uav: the frame rate must be positive");
  const std::string& uav_id = src.id;
  auto calibration = read_calibration(src.calibration);
  if (!calibration.ok()) return calibration.status();
  const std::string& telemetry_path = src.telemetry;
  auto telemetry = read_telemetry_csv(telemetry_path);
  if (!telemetry.ok()) return telemetry.status();
  if (telemetry->empty()) return Status::error(telemetry_path + ": no telemetry rows");
  VideoReaderOptions input_options;
  input_options.timeout_s = 10.0;  // a network camera that stops sending ends the node's run
  input_options.cancel = o.cancel;
  auto reader = VideoReader::open(src.video, input_options);
  if (!reader.ok()) return reader.status();
  VideoWriterOptions vo;
  vo.fps = std::max(1, static_cast<int>(std::lround(src.fps)));
  vo.gop = vo.fps;
  vo.crf = o.crf;
  vo.preset = o.preset;
  vo.klv_stream = true;
  vo.zero_latency = true;
  vo.drop_share = o.drop_share;
  vo.corrupt_share = o.corrupt_share;
  vo.fault_seed = o.fault_seed;
  std::unique_ptr<VideoWriter> writer;  // opened at the first frame: a live input's size is known then

  const CameraIntrinsics& in = calibration->intrinsics;
  const double hfov = 2.0 * std::atan(0.5 * in.width / in.camera_matrix(0, 0)) * 180.0 / M_PI;
  const double vfov = 2.0 * std::atan(0.5 * in.height / in.camera_matrix(1, 1)) * 180.0 / M_PI;
  UavNodeOptions node_options = o.node;
  node_options.compute_flow = true;
  UavNode node(node_options);
  if (o.realtime && o.epoch_us > 0 && wall_clock_us() > o.epoch_us + 1000000)
    spdlog::info("uav {}: joining {:.1f} s after the swarm's start: frames whose time has passed are skipped", uav_id,
                 (wall_clock_us() - o.epoch_us) / 1e6);
  UavStreamSummary summary;
  const int64_t rows = static_cast<int64_t>(telemetry->size());
  const int64_t total = o.max_frames > 0 ? (o.loop ? o.max_frames : std::min<int64_t>(o.max_frames, rows))
                                         : (o.loop ? 0 : rows);
  ProgressBar bar("uav " + uav_id, total, "frames", o.progress);
  Stopwatch watch;
  const int64_t t_first = telemetry->front().t_us;
  const int64_t period_us = static_cast<int64_t>(std::llround(1e6 / vo.fps));
  const int64_t loop_us = telemetry->back().t_us - t_first + period_us;  // one playback's length
  const int64_t epoch_us = o.epoch_us > 0 ? o.epoch_us : wall_clock_us();
  int64_t last_sent_us = INT64_MIN;
  const int64_t min_gap_us = o.max_rate_fps > 0 ? static_cast<int64_t>(1e6 / o.max_rate_fps) : 0;
  int64_t round = 0;  // playbacks completed (--loop)
  if (o.realtime && o.loop && o.epoch_us > 0 && loop_us > 0)
    round = std::max<int64_t>(0, static_cast<int64_t>((wall_clock_us() - epoch_us) * o.speed) / loop_us);
  size_t cursor = 0;
  std::vector<double> onboard_ms;
  cv::Mat frame;
  int64_t index = -1;
  bool damaged = false;
  while (o.max_frames == 0 || summary.sent < o.max_frames) {
    if (o.cancel != nullptr && o.cancel->load()) {
      summary.cancelled = true;
      break;
    }
    if (!(*reader)->read(&frame, &index, &damaged)) {
      if (!o.loop || summary.sent == 0) break;
      auto again = VideoReader::open(src.video, input_options);
      if (!again.ok()) return again.status();
      *reader = std::move(*again);
      node = UavNode(node_options);  // no flow across the jump back to the first frame
      cursor = 0;
      ++round;
      continue;
    }
    while (cursor < telemetry->size() && (*telemetry)[cursor].frame < index) ++cursor;
    if (cursor >= telemetry->size() || (*telemetry)[cursor].frame != index || !(*telemetry)[cursor].is_finite()) {
      ++summary.without_telemetry;
      continue;
    }
    if (damaged) {
      ++summary.damaged;
      continue;
    }
    TelemetrySample t = (*telemetry)[cursor];
    t.t_us += round * loop_us;  // capture times keep increasing across playbacks
    t.frame += round * rows;
    if (min_gap_us > 0 && last_sent_us != INT64_MIN && t.t_us - last_sent_us < min_gap_us) {
      ++summary.dropped_rate;
      continue;
    }
    const int64_t due_us = epoch_us + static_cast<int64_t>(std::llround((t.t_us - t_first) / o.speed));
    if (o.realtime) {
      const int64_t now = wall_clock_us();
      if (now > due_us + static_cast<int64_t>(period_us / o.speed)) {  // its time has passed (a restarted node): catch up, do not queue
        ++summary.skipped_late;
        continue;
      }
      if (due_us > now) std::this_thread::sleep_for(std::chrono::microseconds(due_us - now));
    }
    const uint64_t wall = static_cast<uint64_t>(o.realtime ? std::max(due_us, int64_t{0}) : wall_clock_us());
    const FramePacket p = node.process(t.frame, frame, t);
    klv::Uas0601 m;
    m.precision_time_us = static_cast<uint64_t>(t.t_us);
    m.mission_id = uav_id;
    m.platform_heading_deg = std::fmod(std::fmod(t.attitude.yaw_deg, 360.0) + 360.0, 360.0);
    m.platform_pitch_deg = t.attitude.pitch_deg;
    m.platform_roll_deg = t.attitude.roll_deg;
    m.sensor_latitude_deg = t.lat_deg;
    m.sensor_longitude_deg = t.lon_deg;
    m.sensor_altitude_m = src.ground_alt_m + t.alt_agl_m;  // the ground plane's height + AGL
    m.sensor_hfov_deg = hfov;
    m.sensor_vfov_deg = vfov;
    m.version = 17;
    const std::vector<std::vector<uint8_t>> units = link_units(p, m, wall, o.features_per_chunk);
    if (!writer) {
      if (frame.cols != in.width || frame.rows != in.height)
        return Status::error(src.video + ": frames are " + std::to_string(frame.cols) + "x" + std::to_string(frame.rows) +
                             " but the calibration says " + std::to_string(in.width) + "x" + std::to_string(in.height));
      auto w = VideoWriter::open(target, frame.cols, frame.rows, vo);
      if (!w.ok()) return w.status();
      writer = std::move(*w);
    }
    if (Status s = writer->write(frame, units); !s) return s;
    onboard_ms.push_back((wall_clock_us() - static_cast<int64_t>(wall)) / 1000.0);
    last_sent_us = t.t_us;
    ++summary.sent;
    bar.advance();
  }
  bar.finish();
  if (writer) {
    if (Status s = writer->close(); !s) return s;
    summary.transport_packets = writer->transport_packets();
    summary.transport_dropped = writer->transport_packets_dropped();
    summary.transport_corrupted = writer->transport_packets_corrupted();
  }
  if (o.drop_share > 0 || o.corrupt_share > 0)
    spdlog::info("uav {}: fault injection dropped {} and damaged {} of {} transport packets", uav_id,
                 summary.transport_dropped, summary.transport_corrupted, summary.transport_packets);
  summary.seconds = watch.elapsed_s();
  summary.median_onboard_ms = median(onboard_ms);
  spdlog::info("uav {}: sent {} frames to {} in {:.1f} s ({:.1f} ms capture to sent, median); dropped by --max-rate {}, "
               "without telemetry {}, damaged {}, skipped (late start) {}",
               uav_id, summary.sent, target, summary.seconds, summary.median_onboard_ms, summary.dropped_rate,
               summary.without_telemetry, summary.damaged, summary.skipped_late);
  return summary;
}

}  // namespace skystitch
