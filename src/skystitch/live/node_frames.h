// Where a UAV node (`skystitch uav`, live/uav_stream.h) takes its frames and their telemetry from:
//  - a recorded UAV: a video and its telemetry CSV, rows matched by frame (a scene's, or --telemetry);
//  - a video with its own KLV stream (MISB ST 0601 or EG 0104): each frame's metadata unit, or the
//    last one within a second (a sender may send metadata less often than pictures); times from the
//    first time stamp on the video's clock; the camera from the fields of view unless calibrated;
//  - a video plus a DJI SRT file: the record at each frame's video time (plus an offset);
//  - a video plus a live MAVLink port: the telemetry at each frame's capture time on the node's
//    wall clock (less an offset: the video's delay against the telemetry), known only once the
//    frame is due (NodeFrames::complete()).
// Frames the decoder had to conceal errors in are skipped and counted, as are frames without
// usable telemetry.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "skystitch/io/recorded_scene.h"
#include "skystitch/io/video.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/util/enum_names.h"
#include "skystitch/util/status.h"

namespace skystitch {

enum class NodeTelemetry { kCsv, kKlv, kSrt, kMavlink };
inline constexpr EnumName<NodeTelemetry> kNodeTelemetryNames[] = {{NodeTelemetry::kCsv, "csv"},
                                                                  {NodeTelemetry::kKlv, "klv"},
                                                                  {NodeTelemetry::kSrt, "srt"},
                                                                  {NodeTelemetry::kMavlink, "mavlink"}};

// What a node plays: any video FFmpeg opens (a file, an RTSP or UDP stream) and its telemetry.
struct UavSource {
  std::string id;  // sent as the ST 0601 mission id
  std::string video;
  std::string telemetry;       // telemetry CSV (docs/FORMATS.md), rows matched to frames by index
  std::string srt;             // or a DJI SRT file
  std::string mavlink;         // or udp://HOST:PORT a vehicle sends MAVLink to
                               // (none of the three: the video's own KLV stream)
  std::string calibration;     // camera.yaml; without one: the KLV fields of view, or hfov_deg
  double hfov_deg = 0.0;       // without a calibration: the camera's horizontal field of view
  double time_offset_s = 0.0;  // SRT: added to the video time; MAVLink: the video's delay (subtracted)
  double ground_alt_m = 0.0;   // ellipsoidal height of the ground (KLV: the stream's own where it gives one)
  double fps = 20.0;           // the video's frame rate where its container gives none
  NodeTelemetry kind() const {
    return !telemetry.empty() ? NodeTelemetry::kCsv
           : !srt.empty()     ? NodeTelemetry::kSrt
           : !mavlink.empty() ? NodeTelemetry::kMavlink
                              : NodeTelemetry::kKlv;
  }
};

class NodeFrames {
 public:
  virtual ~NodeFrames() = default;
  static Result<std::unique_ptr<NodeFrames>> open(const UavSource& source, const VideoReaderOptions& options);

  // The next frame and, except for a live telemetry port, its telemetry (finite); false at the end.
  virtual bool next(RecordedFrame* frame) = 0;
  // Once the frame is due (its capture time `wall_us` on the wall clock): a live port's telemetry
  // for it; false when there is none (counted). Other sources: true, unchanged.
  virtual bool complete(RecordedFrame* /*frame*/, int64_t /*wall_us*/) { return true; }
  virtual Status restart() = 0;
  // The camera: known at once with a calibration or a field of view; from a KLV stream's fields of
  // view once a frame has come. An error says what to give.
  virtual Result<CameraCalibration> camera() const = 0;
  virtual double ground_alt_m() const = 0;
  virtual double fps() const = 0;
  virtual int64_t without_telemetry() const = 0;
  virtual int64_t damaged_frames() const = 0;
  virtual int64_t frame_count() const = 0;              // frames of one playback, 0: unknown (a live stream)
  virtual std::optional<int64_t> span_us() const = 0;   // one playback's length in capture time, if known
  virtual std::optional<int64_t> start_us() const = 0;  // the capture time playback starts at, if known
};

}  // namespace skystitch
