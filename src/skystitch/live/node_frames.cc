#include "skystitch/live/node_frames.h"

#include <cmath>
#include <limits>

#include <spdlog/spdlog.h>

#include "skystitch/geometry/camera.h"
#include "skystitch/net/mavlink_udp.h"
#include "skystitch/sensor/dji_srt.h"
#include "skystitch/sensor/misb.h"
#include "skystitch/util/timer.h"

namespace skystitch {

namespace {

constexpr int64_t kKlvHoldUs = 1'000'000;  // a frame keeps the last metadata unit at most this long

// A recorded UAV: its video and telemetry CSV (io/recorded_scene.h).
class RecordingFrames : public NodeFrames {
 public:
  RecordingFrames(const UavSource& s) : src_(s) {}
  Status open(const VideoReaderOptions& options) {
    auto uav = RecordedUav::from_files(src_.id, src_.video, src_.telemetry, src_.calibration);
    if (!uav.ok()) return uav.status();
    uav_ = std::move(*uav);
    auto reader = UavRecordingReader::open(uav_, options);
    if (!reader.ok()) return reader.status();
    reader_ = std::move(*reader);
    return Status();
  }
  bool next(RecordedFrame* f) override { return reader_->next(f); }
  Status restart() override { return reader_->restart(); }
  Result<CameraCalibration> camera() const override { return uav_.calibration; }
  double ground_alt_m() const override { return src_.ground_alt_m; }
  double fps() const override { return src_.fps; }
  int64_t without_telemetry() const override { return reader_->without_telemetry(); }
  int64_t damaged_frames() const override { return reader_->damaged_frames(); }
  int64_t frame_count() const override { return static_cast<int64_t>(uav_.telemetry.size()); }
  std::optional<int64_t> span_us() const override {
    return uav_.telemetry.back().t_us - uav_.telemetry.front().t_us +
           static_cast<int64_t>(std::llround(1e6 / src_.fps));
  }
  std::optional<int64_t> start_us() const override { return uav_.telemetry.front().t_us; }

 private:
  UavSource src_;
  RecordedUav uav_;  // before reader_, which refers to it
  std::unique_ptr<UavRecordingReader> reader_;
};

// Any video with telemetry from its own KLV, an SRT file or a live MAVLink port.
class StreamFrames : public NodeFrames {
 public:
  StreamFrames(const UavSource& s, const VideoReaderOptions& o) : src_(s), options_(o) {}
  Status open();
  bool next(RecordedFrame* f) override;
  bool complete(RecordedFrame* f, int64_t wall_us) override;
  Status restart() override;
  Result<CameraCalibration> camera() const override;
  double ground_alt_m() const override { return track_.ground_m().value_or(src_.ground_alt_m); }
  double fps() const override { return fps_; }
  int64_t without_telemetry() const override { return without_; }
  int64_t damaged_frames() const override { return damaged_; }
  int64_t frame_count() const override { return reader_ ? reader_->frame_count() : 0; }
  std::optional<int64_t> span_us() const override { return std::nullopt; }
  std::optional<int64_t> start_us() const override { return std::nullopt; }

 private:
  Status open_video();
  void take_camera(int width, int height);
  TelemetrySample klv_row(int64_t index, int64_t video_us, const std::vector<std::vector<uint8_t>>& units);
  TelemetrySample srt_row(int64_t video_us) const;

  UavSource src_;
  VideoReaderOptions options_;
  NodeTelemetry kind_ = NodeTelemetry::kKlv;
  std::unique_ptr<VideoReader> reader_;
  std::optional<CameraCalibration> file_camera_;  // --calibration
  std::optional<CameraCalibration> camera_;       // for the frames' size (even: 4:2:0 needs it)
  MisbTrack track_;
  int64_t last_fresh_index_ = -1;
  std::optional<int64_t> t0_us_;  // capture time of video time 0
  std::optional<SrtTrack> srt_;
  std::unique_ptr<MavlinkUdpListener> mavlink_;
  int64_t start_wall_us_ = 0;
  int64_t without_ = 0, damaged_ = 0;
  double fps_ = 20.0;
  bool zoom_warned_ = false;
};

Status StreamFrames::open() {
  kind_ = src_.kind();
  start_wall_us_ = wall_clock_us();
  if (!src_.calibration.empty()) {
    auto c = read_calibration(src_.calibration);
    if (!c.ok()) return c.status();
    file_camera_ = *c;
  } else if (kind_ != NodeTelemetry::kKlv && !(src_.hfov_deg > 0)) {
    return Status::error(src_.video +
                         ": nothing gives the camera: give --calibration camera.yaml or --hfov DEG");
  }
  if (kind_ == NodeTelemetry::kSrt) {
    auto t = read_dji_srt(src_.srt);
    if (!t.ok()) return t.status();
    if (t->records.empty()) return Status::error(src_.srt + ": no telemetry record");
    srt_ = std::move(*t);
    if (!srt_->clock_at_video_start())
      spdlog::warn("uav {}: {} has no clock: capture times count from the node's start", src_.id, src_.srt);
  } else if (kind_ == NodeTelemetry::kMavlink) {
    auto l = MavlinkUdpListener::open(src_.mavlink);
    if (!l.ok()) return l.status();
    mavlink_ = std::move(*l);
    spdlog::info("uav {}: MAVLink telemetry from {} (port {})", src_.id, src_.mavlink, mavlink_->port());
  }
  return open_video();
}

Status StreamFrames::open_video() {
  auto reader = VideoReader::open(src_.video, options_);
  if (!reader.ok()) return reader.status();
  reader_ = std::move(*reader);
  if (kind_ == NodeTelemetry::kKlv && !reader_->has_klv_stream())
    return Status::error(src_.video +
                         ": has no KLV data stream: give its telemetry (--telemetry, --srt or --mavlink)");
  fps_ = reader_->fps() > 0 ? reader_->fps() : src_.fps;
  return Status();
}

Status StreamFrames::restart() {
  last_fresh_index_ = -1;
  return open_video();
}

Result<CameraCalibration> StreamFrames::camera() const {
  if (camera_) return *camera_;
  return Status::error(src_.video +
                       ": no camera yet: its KLV gave no fields of view; give --calibration camera.yaml "
                       "or --hfov DEG");
}

// The camera for frames of `width` x `height`, once: the calibration file, else the field of view
// given, else the KLV's.
void StreamFrames::take_camera(int width, int height) {
  if (camera_) {
    if (kind_ == NodeTelemetry::kKlv && !file_camera_ && !zoom_warned_ && !track_.hfov_deg().empty()) {
      const double f = 0.5 * width / std::tan(0.5 * track_.hfov_deg().back() * M_PI / 180.0);
      if (std::abs(f / camera_->intrinsics.camera_matrix(0, 0) - 1.0) > 0.05) {
        zoom_warned_ = true;
        spdlog::warn(
            "uav {}: the camera zoomed (horizontal field of view now {:.3f} deg); the node keeps the camera "
            "of its first frames",
            src_.id, track_.hfov_deg().back());
      }
    }
    return;
  }
  if (file_camera_) {
    camera_ = file_camera_;
    return;
  }
  double hfov = src_.hfov_deg, vfov = 0.0;
  if (hfov > 0) {
    vfov = vertical_fov_deg(width, height, hfov);
  } else if (!track_.hfov_deg().empty()) {
    hfov = track_.hfov_deg().back();
    vfov = track_.vfov_deg().back();
  } else {
    return;
  }
  CameraCalibration c;
  c.intrinsics = intrinsics_from_fov(width, height, hfov, vfov);
  camera_ = c;
  spdlog::info(
      "uav {}: the camera from its {} field of view: {:.3f} x {:.3f} deg over {}x{} (f = {:.1f} px), "
      "principal point at the centre, no lens distortion",
      src_.id, src_.hfov_deg > 0 ? "given" : "KLV's", hfov, vfov, width, height,
      c.intrinsics.camera_matrix(0, 0));
}

TelemetrySample StreamFrames::klv_row(int64_t index, int64_t video_us,
                                      const std::vector<std::vector<uint8_t>>& units) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  TelemetrySample row;
  row.lat_deg = kNaN;
  if (track_.read(units)) last_fresh_index_ = index;
  const auto& view = track_.view();
  if (!view || last_fresh_index_ < 0 || (index - last_fresh_index_) * 1e6 / fps_ > kKlvHoldUs) return row;
  if (!t0_us_) t0_us_ = (view->time_us ? *view->time_us : start_wall_us_) - video_us;
  row = telemetry_from_view(*view, index, *t0_us_ + video_us);
  // A set without a frame centre elevation or slant range (a skystitch node's own): the ground's
  // height given to the node.
  if (!std::isfinite(row.alt_agl_m) && view->sensor) row.alt_agl_m = view->sensor->alt_m - src_.ground_alt_m;
  return row;
}

TelemetrySample StreamFrames::srt_row(int64_t video_us) const {
  const int64_t offset = std::llround(src_.time_offset_s * 1e6);
  TelemetrySample row;
  row.lat_deg = std::numeric_limits<double>::quiet_NaN();
  if (const auto r = srt_->at(video_us + offset)) row = telemetry_from_srt(*r);
  row.t_us = srt_->clock_at_video_start().value_or(start_wall_us_) + video_us + offset;
  return row;
}

bool StreamFrames::next(RecordedFrame* f) {
  cv::Mat image;
  int64_t index = 0;
  bool damaged = false;
  std::vector<std::vector<uint8_t>> units;
  while (reader_->read(&image, &index, &damaged, kind_ == NodeTelemetry::kKlv ? &units : nullptr)) {
    const int64_t video_us = std::llround(static_cast<double>(index) * 1e6 / fps_);
    TelemetrySample row;
    if (kind_ == NodeTelemetry::kKlv) {
      row = klv_row(index, video_us, units);  // read before the damage check: the metadata is intact
    } else if (kind_ == NodeTelemetry::kSrt) {
      row = srt_row(video_us);
    } else {
      row.t_us = start_wall_us_ + video_us;  // the telemetry comes when the frame is due (complete())
    }
    if (damaged) {
      ++damaged_;  // concealed decoding errors: pixels may be displaced
      continue;
    }
    if (kind_ != NodeTelemetry::kMavlink && !row.is_finite()) {
      ++without_;
      continue;
    }
    const int w = image.cols & ~1, h = image.rows & ~1;
    take_camera(w, h);
    row.frame = index;
    f->frame = index;
    f->image = (w == image.cols && h == image.rows) ? image : image(cv::Rect(0, 0, w, h)).clone();
    f->telemetry = row;
    f->telemetry_held = kind_ == NodeTelemetry::kKlv && last_fresh_index_ != index;
    f->row = static_cast<size_t>(index);
    return true;
  }
  return false;
}

bool StreamFrames::complete(RecordedFrame* f, int64_t wall_us) {
  if (kind_ != NodeTelemetry::kMavlink) return true;
  const auto t = mavlink_->at(wall_us - std::llround(src_.time_offset_s * 1e6));
  if (!t || !t->is_finite()) {
    if (without_++ == 0)
      spdlog::warn(
          "uav {}: no usable MAVLink telemetry for a frame yet ({} datagrams on port {}): such frames are not "
          "sent (counted)",
          src_.id, mavlink_->datagrams(), mavlink_->port());
    return false;
  }
  const int64_t frame = f->frame;
  f->telemetry = *t;
  f->telemetry.frame = frame;
  f->telemetry.t_us = wall_us;
  return true;
}

}  // namespace

Result<std::unique_ptr<NodeFrames>> NodeFrames::open(const UavSource& source,
                                                     const VideoReaderOptions& options) {
  if (source.kind() == NodeTelemetry::kCsv) {
    auto r = std::make_unique<RecordingFrames>(source);
    if (Status s = r->open(options); !s) return s;
    return std::unique_ptr<NodeFrames>(std::move(r));
  }
  auto r = std::make_unique<StreamFrames>(source, options);
  if (Status s = r->open(); !s) return s;
  return std::unique_ptr<NodeFrames>(std::move(r));
}

}  // namespace skystitch
