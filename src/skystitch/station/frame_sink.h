// Where stitched frame sets go. Every output of a run is a FrameSink: the recording, frames.jsonl,
// the re-stream, the browser view (net/http_view.h); a driver adds the ones it wants to a
// FrameOutputs and hands it each frame set. Pictures go to every sink first (their times are part
// of the record), then the frame set's record.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "skystitch/compose/canvas.h"
#include "skystitch/geo/wgs84.h"
#include "skystitch/io/video.h"
#include "skystitch/station/frame_alignment.h"
#include "skystitch/station/frame_packet.h"
#include "skystitch/util/status.h"

namespace skystitch {

class FrameSink {
 public:
  virtual ~FrameSink() = default;
  // The timings_ms entry this sink's picture time adds to ("encode", "jpeg"); empty: untimed.
  virtual std::string timing_key() const { return {}; }
  // An error ends the run (the recording cannot be written); a sink whose failure should not
  // (a re-stream) logs it and returns OK.
  virtual Status write_picture(const FrameSet& set, const cv::Mat& pano) {
    (void)set, (void)pano;
    return Status();
  }
  virtual Status write_record(const nlohmann::json& record) {
    (void)record;
    return Status();
  }
  // Flushes and finalises (also on destruction, where errors can only be logged).
  virtual Status close() { return Status(); }
};

class FrameOutputs {
 public:
  // `timing_keys`: timings every record holds, 0 when no sink adds to them.
  explicit FrameOutputs(std::vector<std::string> timing_keys = {}) : timing_keys_(std::move(timing_keys)) {}
  void add(std::unique_ptr<FrameSink> sink) { sinks_.push_back(std::move(sink)); }
  bool empty() const { return sinks_.empty(); }
  // The pictures (each sink's time into alignment->timings_ms), then the record `make_record`
  // builds from the alignment with those times. The first error stops the frame set there.
  Status write(const FrameSet& set, const cv::Mat& pano, FrameAlignment* alignment,
               const std::function<nlohmann::json(const FrameAlignment&)>& make_record);
  // Closes every sink; the first error is returned.
  Status close();

 private:
  std::vector<std::string> timing_keys_;
  std::vector<std::unique_ptr<FrameSink>> sinks_;
};

// The recording: H.264 in MP4 (`options.fragmented` for a live run: a killed station leaves a file
// playable up to its last fragment). Timed as "encode".
Result<std::unique_ptr<FrameSink>> open_recording_sink(const std::string& path, const Canvas& canvas,
                                                       const VideoWriterOptions& options);
// frames.jsonl: one record per line, flushed per frame set.
Result<std::unique_ptr<FrameSink>> open_jsonl_sink(const std::string& path);
// The re-stream: the panorama as MPEG-TS (zero latency) whose KLV is an ST 0601 set with the
// panorama's corner coordinates (tags 82-89). A failed write is logged once; the run goes on.
// Timed as "encode".
Result<std::unique_ptr<FrameSink>> open_restream_sink(const std::string& url, const Canvas& canvas,
                                                      const LocalEnu& enu, const VideoWriterOptions& options);

}  // namespace skystitch
