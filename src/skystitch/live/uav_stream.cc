#include "skystitch/live/uav_stream.h"

#include <chrono>
#include <cmath>
#include <thread>

#include <spdlog/spdlog.h>

#include "skystitch/io/recorded_scene.h"
#include "skystitch/io/video.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/net/uav_link.h"
#include "skystitch/util/progress.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/timer.h"

namespace skystitch {

OptionProblems UavStreamOptions::check() const {
  return OptionProblems()
      .nested("node", node.check())
      .at_least("max_rate_fps", max_rate_fps, 0.0)
      .at_least("max_frames", max_frames, int64_t{0})
      .at_least("epoch_us", epoch_us, int64_t{0})
      .above("speed", speed, 0.0)
      .at_least("features_per_chunk", features_per_chunk, 1)
      .in_range("crf", crf, 0, 51)
      .at_least("drop_share", drop_share, 0.0)
      .at_least("corrupt_share", corrupt_share, 0.0)
      .at_most("drop_share + corrupt_share", drop_share + corrupt_share, 1.0);
}

Result<UavSource> scene_uav_source(const std::string& scene_dir, const std::string& uav_id) {
  auto scene = RecordedScene::open(scene_dir, {true, uav_id});
  if (!scene.ok()) return scene.status();
  const RecordedUav& u = scene->uavs().front();
  UavSource s;
  s.id = u.id;
  s.video = u.video_path;
  s.telemetry = u.telemetry_path;
  s.calibration = u.calibration_path;
  s.ground_alt_m = scene->info().reference.alt_m;
  s.fps = scene->fps();
  return s;
}

Result<UavStreamSummary> stream_uav(const std::string& scene_dir, const std::string& uav_id, const std::string& target,
                                    const UavStreamOptions& o) {
  auto src = scene_uav_source(scene_dir, uav_id);
  if (!src.ok()) return src.status();
  return stream_uav(*src, target, o);
}

namespace {

// One run of a node: its recording read frame by frame, paced, processed on board and sent.
class NodeRun {
 public:
  NodeRun(const UavSource& src, const std::string& target, const UavStreamOptions& o)
      : src_(src), target_(target), o_(o), node_(node_options(o)) {}
  Status open();
  Result<UavStreamSummary> run();

 private:
  static UavNodeOptions node_options(const UavStreamOptions& o) {
    UavNodeOptions n = o.node;
    n.compute_flow = true;
    return n;
  }
  bool next(RecordedFrame* f);
  Status take_camera();
  bool pace(const TelemetrySample& t, uint64_t* wall_us);
  klv::Uas0601 st0601(const TelemetrySample& t) const;
  Status send(const RecordedFrame& f, const TelemetrySample& t, uint64_t wall_us);

  const UavSource& src_;
  const std::string& target_;
  const UavStreamOptions& o_;
  std::unique_ptr<NodeFrames> frames_;
  std::optional<CameraCalibration> camera_;  // known at once, or (KLV) with the first frame
  VideoWriterOptions vo_;
  std::unique_ptr<VideoWriter> writer_;  // opened at the first frame: a live input's size is known then
  UavNodeOptions node_options_;
  UavNode node_;
  UavStreamSummary summary_;
  double hfov_deg_ = 0, vfov_deg_ = 0;
  int64_t period_us_ = 0, loop_us_ = 0, epoch_us_ = 0, rows_ = 0;
  std::optional<int64_t> t_first_;                // capture time of the first frame
  int64_t last_t_us_ = 0;                         // of the last frame read in this playback
  int64_t last_sent_us_ = INT64_MIN, round_ = 0;  // round: playbacks completed (--loop)
  std::vector<double> onboard_ms_;
};

Status NodeRun::open() {
  if (Status s = o_.check().status("uav"); !s) return s;
  if (!(src_.fps > 0)) return Status::error("uav: the frame rate must be positive");
  if (src_.kind() == NodeTelemetry::kMavlink && (!o_.realtime || o_.loop || o_.speed != 1.0))
    return Status::error("uav: live MAVLink telemetry pairs frames by the wall clock: no --fast, --loop or --speed");
  node_options_ = node_options(o_);
  VideoReaderOptions input;
  input.timeout_s = 10.0;  // a network camera that stops sending ends the node's run
  input.cancel = o_.cancel;
  auto frames = NodeFrames::open(src_, input);
  if (!frames.ok()) return frames.status();
  frames_ = std::move(*frames);
  if (frames_->camera().ok())
    if (Status s = take_camera(); !s) return s;
  t_first_ = frames_->start_us();  // a recording's first row (every node of a swarm paces from it)
  vo_.fps = std::max(1, static_cast<int>(std::lround(frames_->fps())));
  vo_.gop = vo_.fps;
  vo_.crf = o_.crf;
  vo_.preset = o_.preset;
  vo_.klv_stream = true;
  vo_.zero_latency = true;
  vo_.drop_share = o_.drop_share;
  vo_.corrupt_share = o_.corrupt_share;
  vo_.fault_seed = o_.fault_seed;
  rows_ = frames_->frame_count();
  period_us_ = static_cast<int64_t>(std::llround(1e6 / frames_->fps()));
  loop_us_ = frames_->span_us().value_or(0);  // else known when the first playback ends
  epoch_us_ = o_.epoch_us > 0 ? o_.epoch_us : wall_clock_us();
  if (o_.realtime && o_.epoch_us > 0 && wall_clock_us() > o_.epoch_us + 1000000)
    spdlog::info("uav {}: joining {:.1f} s after the swarm's start: frames whose time has passed are skipped", src_.id,
                 (wall_clock_us() - o_.epoch_us) / 1e6);
  if (o_.realtime && o_.loop && o_.epoch_us > 0 && loop_us_ > 0)
    round_ = std::max<int64_t>(0, static_cast<int64_t>((wall_clock_us() - epoch_us_) * o_.speed) / loop_us_);
  return Status();
}

// The camera, once known: the node corrects a distorting lens before sending, and ST 0601 carries
// its fields of view.
Status NodeRun::take_camera() {
  if (camera_) return Status();
  auto c = frames_->camera();
  if (!c.ok()) return c.status();
  camera_ = *c;
  node_options_.lens = camera_->intrinsics;
  node_ = UavNode(node_options_);
  const CameraIntrinsics& in = camera_->intrinsics;
  hfov_deg_ = 2.0 * std::atan(0.5 * in.width / in.camera_matrix(0, 0)) * 180.0 / M_PI;
  vfov_deg_ = 2.0 * std::atan(0.5 * in.height / in.camera_matrix(1, 1)) * 180.0 / M_PI;
  return Status();
}

// The next frame with usable telemetry, playing the recording again at its end with --loop.
bool NodeRun::next(RecordedFrame* f) {
  while (!frames_->next(f)) {
    if (!o_.loop || summary_.sent == 0) return false;
    if (loop_us_ <= 0 && t_first_) loop_us_ = last_t_us_ - *t_first_ + period_us_;  // the first playback's length
    if (Status s = frames_->restart(); !s) {
      spdlog::error("uav {}: {}", src_.id, s.message());
      return false;
    }
    node_ = UavNode(node_options_);  // no flow across the jump back to the first frame
    ++round_;
  }
  if (!t_first_) t_first_ = f->telemetry.t_us;
  last_t_us_ = f->telemetry.t_us;
  return true;
}

// Waits for the frame's time in real time; false when it is to be dropped (--max-rate, or its time
// passed for a node that joined a swarm late). *wall_us: the capture time on the wall clock.
bool NodeRun::pace(const TelemetrySample& t, uint64_t* wall_us) {
  const int64_t min_gap_us = o_.max_rate_fps > 0 ? static_cast<int64_t>(1e6 / o_.max_rate_fps) : 0;
  if (min_gap_us > 0 && last_sent_us_ != INT64_MIN && t.t_us - last_sent_us_ < min_gap_us) {
    ++summary_.dropped_rate;
    return false;
  }
  if (!o_.realtime) {
    *wall_us = static_cast<uint64_t>(wall_clock_us());
    return true;
  }
  int64_t due_us = epoch_us_ + static_cast<int64_t>(std::llround((t.t_us - t_first_.value_or(t.t_us)) / o_.speed));
  const int64_t now = wall_clock_us();
  const int64_t slack = static_cast<int64_t>(period_us_ / o_.speed);
  if (now > due_us + slack) {
    if (o_.epoch_us > 0) {  // a swarm's shared epoch: catch up, do not queue
      ++summary_.skipped_late;
      return false;
    }
    // Our own clock: this node could not keep up (a loaded machine). Send late, keep every frame.
    ++summary_.sent_late;
    epoch_us_ += now - due_us;
    due_us = now;
  }
  if (due_us > now) std::this_thread::sleep_for(std::chrono::microseconds(due_us - now));
  *wall_us = static_cast<uint64_t>(std::max(due_us, int64_t{0}));
  return true;
}

klv::Uas0601 NodeRun::st0601(const TelemetrySample& t) const {
  klv::Uas0601 m;
  m.precision_time_us = static_cast<uint64_t>(t.t_us);
  m.mission_id = src_.id;
  m.platform_heading_deg = std::fmod(std::fmod(t.attitude.yaw_deg, 360.0) + 360.0, 360.0);
  m.platform_pitch_deg = t.attitude.pitch_deg;
  m.platform_roll_deg = t.attitude.roll_deg;
  m.sensor_latitude_deg = t.lat_deg;
  m.sensor_longitude_deg = t.lon_deg;
  m.sensor_altitude_m = frames_->ground_alt_m() + t.alt_agl_m;  // the ground plane's height + AGL
  m.sensor_hfov_deg = hfov_deg_;
  m.sensor_vfov_deg = vfov_deg_;
  m.version = 17;
  return m;
}

Status NodeRun::send(const RecordedFrame& f, const TelemetrySample& t, uint64_t wall_us) {
  const FramePacket p = node_.process(t.frame, f.image, t);  // p.image: the frame through the lens correction
  const std::vector<std::vector<uint8_t>> units = link_units(p, st0601(t), wall_us, o_.features_per_chunk);
  if (!writer_) {
    const CameraIntrinsics& in = camera_->intrinsics;
    if (f.image.cols != in.width || f.image.rows != in.height)
      return Status::error(src_.video + ": frames are " + std::to_string(f.image.cols) + "x" +
                           std::to_string(f.image.rows) + " but the calibration says " + std::to_string(in.width) +
                           "x" + std::to_string(in.height));
    auto w = VideoWriter::open(target_, f.image.cols, f.image.rows, vo_);
    if (!w.ok()) return w.status();
    writer_ = std::move(*w);
  }
  if (Status s = writer_->write(p.image, units); !s) return s;
  onboard_ms_.push_back((wall_clock_us() - static_cast<int64_t>(wall_us)) / 1000.0);
  last_sent_us_ = t.t_us;
  ++summary_.sent;
  return Status();
}

Result<UavStreamSummary> NodeRun::run() {
  const int64_t total = o_.max_frames > 0 ? (o_.loop ? o_.max_frames : std::min<int64_t>(o_.max_frames, rows_))
                                          : (o_.loop ? 0 : rows_);
  ProgressBar bar("uav " + src_.id, total, "frames", o_.progress);
  Stopwatch watch;
  RecordedFrame f;
  while (o_.max_frames == 0 || summary_.sent < o_.max_frames) {
    if (o_.cancel != nullptr && o_.cancel->load()) {
      summary_.cancelled = true;
      break;
    }
    if (!next(&f)) break;
    if (!camera_)
      if (Status s = take_camera(); !s) return s;
    TelemetrySample t = f.telemetry;
    t.t_us += round_ * loop_us_;  // capture times keep increasing across playbacks
    t.frame += round_ * std::max<int64_t>(rows_, f.frame + 1);
    uint64_t wall_us = 0;
    if (!pace(t, &wall_us)) continue;
    if (!frames_->complete(&f, static_cast<int64_t>(wall_us))) continue;  // a live port's telemetry, now due
    if (src_.kind() == NodeTelemetry::kMavlink) t = f.telemetry;
    if (Status s = send(f, t, wall_us); !s) return s;
    bar.advance();
  }
  bar.finish();
  summary_.without_telemetry = frames_->without_telemetry();
  summary_.damaged = frames_->damaged_frames();
  if (writer_) {
    if (Status s = writer_->close(); !s) return s;
    summary_.transport_packets = writer_->transport_packets();
    summary_.transport_dropped = writer_->transport_packets_dropped();
    summary_.transport_corrupted = writer_->transport_packets_corrupted();
  }
  if (o_.drop_share > 0 || o_.corrupt_share > 0)
    spdlog::info("uav {}: fault injection dropped {} and damaged {} of {} transport packets", src_.id,
                 summary_.transport_dropped, summary_.transport_corrupted, summary_.transport_packets);
  summary_.seconds = watch.elapsed_s();
  summary_.median_onboard_ms = median(onboard_ms_);
  spdlog::info("uav {}: sent {} frames to {} in {:.1f} s ({:.1f} ms capture to sent, median); dropped by --max-rate {}, "
               "without telemetry {}, damaged {}, skipped (late start) {}, sent late (behind real time) {}",
               src_.id, summary_.sent, target_, summary_.seconds, summary_.median_onboard_ms, summary_.dropped_rate,
               summary_.without_telemetry, summary_.damaged, summary_.skipped_late, summary_.sent_late);
  return summary_;
}

}  // namespace

Result<UavStreamSummary> stream_uav(const UavSource& src, const std::string& target, const UavStreamOptions& o) {
  NodeRun run(src, target, o);
  if (Status s = run.open(); !s) return s;
  return run.run();
}

}  // namespace skystitch
