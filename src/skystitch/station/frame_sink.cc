#include "skystitch/station/frame_sink.h"

#include <algorithm>
#include <fstream>

#include <spdlog/spdlog.h>

#include "skystitch/klv/st0601.h"
#include "skystitch/station/frame_record.h"
#include "skystitch/util/timer.h"

namespace skystitch {

Status FrameOutputs::write(const FrameSet& set, const cv::Mat& pano, FrameAlignment* alignment,
                           const std::function<nlohmann::json(const FrameAlignment&)>& make_record) {
  for (const std::string& key : timing_keys_) alignment->timings_ms[key] = 0.0;
  for (const auto& sink : sinks_) {
    Stopwatch watch;
    if (Status s = sink->write_picture(set, pano); !s) return s;
    const std::string key = sink->timing_key();
    if (!key.empty()) alignment->timings_ms[key] += watch.elapsed_ms();
  }
  const nlohmann::json record = make_record(*alignment);
  for (const auto& sink : sinks_)
    if (Status s = sink->write_record(record); !s) return s;
  return Status();
}

Status FrameOutputs::close() {
  Status first;
  for (const auto& sink : sinks_)
    if (Status s = sink->close(); !s && first.ok()) first = s;
  return first;
}

namespace {

class VideoSink : public FrameSink {
 public:
  explicit VideoSink(std::unique_ptr<VideoWriter> writer) : writer_(std::move(writer)) {}
  std::string timing_key() const override { return "encode"; }
  Status write_picture(const FrameSet&, const cv::Mat& pano) override { return writer_->write(pano); }
  Status close() override { return writer_->close(); }

 private:
  std::unique_ptr<VideoWriter> writer_;
};

class JsonlSink : public FrameSink {
 public:
  JsonlSink(std::string path, std::ofstream out) : path_(std::move(path)), out_(std::move(out)) {}
  Status write_record(const nlohmann::json& record) override {
    // Text that is not UTF-8 (an id from a scene file) is replaced, not thrown over.
    out_ << record.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) << '\n';
    out_.flush();
    if (!out_) return Status::error(path_ + ": write failed (disk full?)");
    return Status();
  }

 private:
  std::string path_;
  std::ofstream out_;
};

class RestreamSink : public FrameSink {
 public:
  RestreamSink(std::string url, std::unique_ptr<VideoWriter> writer, const std::array<Geodetic, 4>& corners)
      : url_(std::move(url)), writer_(std::move(writer)) {
    for (int k = 0; k < 4; ++k) corners_[2 * k] = corners[k].lat_deg, corners_[2 * k + 1] = corners[k].lon_deg;
  }
  std::string timing_key() const override { return "encode"; }
  Status write_picture(const FrameSet& set, const cv::Mat& pano) override {
    klv::Uas0601 m;
    m.precision_time_us = static_cast<uint64_t>(std::max<int64_t>(0, set.t_us));
    m.mission_id = "skystitch panorama";
    m.corners_deg = corners_;
    m.version = 17;
    if (Status s = writer_->write(pano, klv::encode_0601(m)); !s && !logged_) {
      logged_ = true;
      spdlog::warn("re-stream {}: {} (the recording goes on; logged once)", url_, s.message());
    }
    return Status();
  }
  Status close() override {
    (void)writer_->close();  // a receiver that went away is not the run's failure
    return Status();
  }

 private:
  std::string url_;
  std::unique_ptr<VideoWriter> writer_;
  std::array<double, 8> corners_{};
  bool logged_ = false;
};

}  // namespace

Result<std::unique_ptr<FrameSink>> open_recording_sink(const std::string& path, const Canvas& canvas,
                                                       const VideoWriterOptions& options) {
  auto w = VideoWriter::open(path, canvas.width, canvas.height, options);
  if (!w.ok()) return w.status();
  return std::unique_ptr<FrameSink>(new VideoSink(std::move(*w)));
}

Result<std::unique_ptr<FrameSink>> open_jsonl_sink(const std::string& path) {
  std::ofstream out(path, std::ios::trunc);
  if (!out) return Status::error(path + ": cannot write");
  return std::unique_ptr<FrameSink>(new JsonlSink(path, std::move(out)));
}

Result<std::unique_ptr<FrameSink>> open_restream_sink(const std::string& url, const Canvas& canvas, const LocalEnu& enu,
                                                      const VideoWriterOptions& options) {
  VideoWriterOptions o = options;
  o.fragmented = false;
  o.klv_stream = true;
  o.zero_latency = true;
  auto w = VideoWriter::open(url, canvas.width, canvas.height, o);
  if (!w.ok()) return w.status();
  return std::unique_ptr<FrameSink>(new RestreamSink(url, std::move(*w), canvas_corners(canvas, enu)));
}

}  // namespace skystitch
