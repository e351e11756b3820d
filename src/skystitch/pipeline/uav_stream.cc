#include "skystitch/pipeline/uav_stream.h"

#include <chrono>
#include <cmath>
#include <thread>

#include <spdlog/spdlog.h>

#include "skystitch/io/scene.h"
#include "skystitch/io/video.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/klv/uav_set.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/util/progress.h"
#include "skystitch/util/timer.h"

namespace skystitch {

Result<UavStreamSummary> stream_uav(const std::string& scene_dir, const std::string& uav_id, const std::string& target,
                                    const UavStreamOptions& o) {
  if (!o.check()) return Status::error("uav: invalid options");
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
  auto calibration = read_calibration(SceneInfo::resolve(scene_dir, uav->calibration));
  if (!calibration.ok()) return calibration.status();
  const std::string telemetry_path = SceneInfo::resolve(scene_dir, uav->telemetry);
  auto telemetry = read_telemetry_csv(telemetry_path);
  if (!telemetry.ok()) return telemetry.status();
  if (telemetry->empty()) return Status::error(telemetry_path + ": no telemetry rows");
  auto reader = VideoReader::open(SceneInfo::resolve(scene_dir, uav->video));
  if (!reader.ok()) return reader.status();
  const int width = (*reader)->width(), height = (*reader)->height();
  VideoWriterOptions vo;
  vo.fps = std::max(1, static_cast<int>(std::lround(scene->fps > 0 ? scene->fps : 20.0)));
  vo.gop = vo.fps;
  vo.crf = o.crf;
  vo.preset = o.preset;
  vo.klv_stream = true;
  vo.drop_share = o.drop_share;
  vo.corrupt_share = o.corrupt_share;
  vo.fault_seed = o.fault_seed;
  auto writer = VideoWriter::open(target, width, height, vo);
  if (!writer.ok()) return writer.status();

  const CameraIntrinsics& in = calibration->intrinsics;
  const double hfov = 2.0 * std::atan(0.5 * in.width / in.camera_matrix(0, 0)) * 180.0 / M_PI;
  const double vfov = 2.0 * std::atan(0.5 * in.height / in.camera_matrix(1, 1)) * 180.0 / M_PI;
  UavNodeOptions node_options = o.node;
  node_options.compute_flow = true;
  UavNode node(node_options);
  UavStreamSummary summary;
  const int64_t total = o.max_frames > 0 ? std::min<int64_t>(o.max_frames, telemetry->size())
                                         : static_cast<int64_t>(telemetry->size());
  ProgressBar bar("uav " + uav_id, total, "frames", o.progress);
  Stopwatch watch;
  const auto start = std::chrono::steady_clock::now();
  const int64_t t_first = telemetry->front().t_us;
  int64_t last_sent_us = INT64_MIN;
  const int64_t min_gap_us = o.max_rate_fps > 0 ? static_cast<int64_t>(1e6 / o.max_rate_fps) : 0;
  size_t cursor = 0;
  cv::Mat frame;
  int64_t index = -1;
  bool damaged = false;
  while ((o.max_frames == 0 || summary.sent < o.max_frames) && (*reader)->read(&frame, &index, &damaged)) {
    if (o.cancel != nullptr && o.cancel->load()) {
      summary.cancelled = true;
      break;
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
    const TelemetrySample& t = (*telemetry)[cursor];
    if (min_gap_us > 0 && last_sent_us != INT64_MIN && t.t_us - last_sent_us < min_gap_us) {
      ++summary.dropped_rate;
      continue;
    }
    if (o.realtime) std::this_thread::sleep_until(start + std::chrono::microseconds(t.t_us - t_first));
    const FramePacket p = node.process(index, frame, t);
    klv::Uas0601 m;
    m.precision_time_us = static_cast<uint64_t>(t.t_us);
    m.platform_heading_deg = std::fmod(std::fmod(t.attitude.yaw_deg, 360.0) + 360.0, 360.0);
    m.platform_pitch_deg = t.attitude.pitch_deg;
    m.platform_roll_deg = t.attitude.roll_deg;
    m.sensor_latitude_deg = t.lat_deg;
    m.sensor_longitude_deg = t.lon_deg;
    m.sensor_altitude_m = scene->reference.alt_m + t.alt_agl_m;  // the ground plane's height + AGL
    m.sensor_hfov_deg = hfov;
    m.sensor_vfov_deg = vfov;
    m.version = 17;
    std::vector<uint8_t> klv = klv::encode_0601(m);
    klv::UavSet u;
    u.frame = index;
    u.t_us = static_cast<uint64_t>(t.t_us);
    u.features = p.features;
    u.flow_valid = p.flow_valid;
    u.flow_from_frame = p.flow_from_frame;
    for (int k = 0; k < 9; ++k) u.flow_now_from_prev[k] = p.flow_now_from_prev(k / 3, k % 3);
    u.flow_inliers = static_cast<uint32_t>(std::max(0, p.flow_inliers));
    u.telemetry_valid = true;
    u.telemetry = {t.lat_deg, t.lon_deg, t.alt_agl_m, t.attitude.roll_deg, t.attitude.pitch_deg, t.attitude.yaw_deg};
    const std::vector<uint8_t> private_set = klv::encode_uav_set(u);
    klv.insert(klv.end(), private_set.begin(), private_set.end());
    if (Status s = (*writer)->write(frame, klv); !s) return s;
    last_sent_us = t.t_us;
    ++summary.sent;
    bar.advance();
  }
  bar.finish();
  if (Status s = (*writer)->close(); !s) return s;
  summary.transport_packets = (*writer)->transport_packets();
  summary.transport_dropped = (*writer)->transport_packets_dropped();
  summary.transport_corrupted = (*writer)->transport_packets_corrupted();
  if (o.drop_share > 0 || o.corrupt_share > 0)
    spdlog::info("uav {}: fault injection dropped {} and damaged {} of {} transport packets", uav_id,
                 summary.transport_dropped, summary.transport_corrupted, summary.transport_packets);
  summary.seconds = watch.elapsed_s();
  spdlog::info("uav {}: sent {} frames to {} in {:.1f} s; dropped by --max-rate {}, without telemetry {}, damaged {}",
               uav_id, summary.sent, target, summary.seconds, summary.dropped_rate, summary.without_telemetry,
               summary.damaged);
  return summary;
}

}  // namespace skystitch
