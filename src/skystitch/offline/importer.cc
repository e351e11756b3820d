#include "skystitch/offline/importer.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <optional>

#include <spdlog/spdlog.h>

#include "skystitch/io/video.h"
#include "skystitch/klv/eg0104.h"
#include "skystitch/klv/st0601.h"
#include "skystitch/offline/importer_common.h"
#include "skystitch/sensor/dji_srt.h"
#include "skystitch/sensor/mavlink.h"
#include "skystitch/sensor/misb.h"
#include "skystitch/util/progress.h"
#include "skystitch/util/statistics.h"
#include "skystitch/util/units.h"

namespace skystitch {

namespace fs = std::filesystem;
using namespace import_detail;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

TelemetrySample invalid_row() {
  TelemetrySample s;
  s.lat_deg = s.lon_deg = s.alt_agl_m = kNaN;
  s.attitude = {kNaN, kNaN, kNaN};
  return s;
}

struct VideoFrames {
  std::vector<int64_t> video_us;                     // of each frame written
  std::vector<std::optional<TelemetrySample>> klv;   // KLV: the frame's row
  std::optional<int64_t> klv_t0_us;                  // KLV: UNIX time of video time 0
  MisbTrack state;
  int64_t held = 0;
  int width = 0, height = 0;
  double fps = 0.0;
};

// Decodes the video, writes its frames and, for KLV, reads every frame's metadata.
Result<SourceFiles> read_video(const std::string& path, bool with_klv, const std::string& out_dir,
                               const ImportOptions& o, VideoFrames* out, ImportSummary* summary) {
  auto reader = VideoReader::open(path);
  if (!reader.ok()) return reader.status();
  VideoReader& r = **reader;
  if (with_klv && !r.has_klv_stream()) return Status::error(path + ": has no KLV data stream (give --srt or --tlog)");
  out->fps = r.fps() > 0.0 ? r.fps() : 25.0;
  if (r.fps() <= 0.0) warn(summary, path + ": the container gives no frame rate; 25 Hz assumed");
  out->width = r.width() & ~1;  // 4:2:0 needs even sizes
  out->height = r.height() & ~1;
  auto files = SourceFiles::open(out_dir, "uav00", out->width, out->height, out->fps, o);
  if (!files.ok()) return files.status();
  ProgressBar bar("import " + fs::path(path).filename().string(), r.frame_count(), "frames", o.progress);
  cv::Mat bgr;
  int64_t index = 0;
  std::vector<std::vector<uint8_t>> units;
  while (r.read(&bgr, &index, nullptr, with_klv ? &units : nullptr)) {
    if (o.max_frames > 0 && static_cast<int64_t>(out->video_us.size()) >= o.max_frames) break;
    const int64_t video_us = std::llround(static_cast<double>(index) * 1e6 / out->fps);
    if (Status s = files->add_frame(bgr(cv::Rect(0, 0, out->width, out->height))); !s.ok()) return s;
    out->video_us.push_back(video_us);
    if (with_klv) {
      const bool fresh = out->state.read(units);
      out->held += !fresh && out->state.view().has_value();
      std::optional<TelemetrySample> row;
      if (const auto& view = out->state.view()) {
        row = telemetry_from_view(*view, 0, 0);
        if (!out->klv_t0_us && fresh && view->time_us) out->klv_t0_us = *view->time_us - video_us;
      }
      out->klv.push_back(row);
    }
    bar.advance();
  }
  bar.finish();
  if (out->video_us.empty()) return Status::error(path + ": no frame could be decoded");
  if (r.corrupt_packets() > 0) warn(summary, path + ": " + std::to_string(r.corrupt_packets()) + " corrupt video packets skipped");
  return files;
}

// KLV rows: the frame's view; times from the first time stamp, advanced by the video's own clock
// (a sender's KLV can come at a lower rate than the frames, or repeat a time).
Result<CameraCalibration> klv_rows(const std::string& path, VideoFrames& v, const ImportOptions& o,
                                   std::vector<TelemetrySample>* rows, ImportSummary* summary) {
  if (!v.klv_t0_us) warn(summary, path + ": no KLV time stamp; capture times count from the UNIX epoch");
  const int64_t t0 = v.klv_t0_us.value_or(0);
  for (size_t k = 0; k < v.video_us.size(); ++k) {
    TelemetrySample row = v.klv[k] ? *v.klv[k] : invalid_row();
    row.t_us = t0 + v.video_us[k];
    summary->frames_without_telemetry += !row.is_finite();
    rows->push_back(row);
  }
  summary->frames_held = v.held;
  if (v.state.bad_units() > 0)
    warn(summary, path + ": " + std::to_string(v.state.bad_units()) + " KLV units refused (checksum or structure)");
  std::optional<CameraIntrinsics> from_fov;
  if (!v.state.hfov_deg().empty()) {
    const double h = median(v.state.hfov_deg()), vv = median(v.state.vfov_deg());
    const auto [lo, hi] = std::minmax_element(v.state.hfov_deg().begin(), v.state.hfov_deg().end());
    if (*hi > 1.05 * *lo)
      warn(summary, path + ": the camera zoomed (horizontal field of view " + std::to_string(*lo) + " to " +
                        std::to_string(*hi) + " degrees); the calibration holds the median");
    from_fov = intrinsics_from_fov(v.width, v.height, h, vv);
  }
  return camera_for(o, v.width, v.height, from_fov ? &*from_fov : nullptr, path);
}

// SRT rows: the record at each frame's video time (plus the offset).
Status srt_rows(const SrtTrack& track, const VideoFrames& v, const ImportOptions& o,
                std::vector<TelemetrySample>* rows, ImportSummary* summary) {
  const int64_t offset = std::llround(o.time_offset_s * 1e6);
  const std::optional<int64_t> t0 = track.clock_at_video_start();
  if (!t0) warn(summary, o.srt_path + ": no clock in the SRT; capture times count from the UNIX epoch");
  bool attitude_missing = false;
  for (int64_t video_us : v.video_us) {
    TelemetrySample row = invalid_row();
    if (const auto r = track.at(video_us + offset)) {
      row = telemetry_from_srt(*r);
      attitude_missing |= !r->airframe;
    }
    row.t_us = t0.value_or(0) + video_us + offset;
    summary->frames_without_telemetry += !row.is_finite();
    rows->push_back(row);
  }
  if (attitude_missing) warn(summary, o.srt_path + ": the SRT carries no airframe attitude: its rows give positions only");
  return Status::ok_status();
}

// tlog rows: the log resampled at each frame's UNIX time, the video's start being the log's first
// ATTITUDE plus the offset.
Status tlog_rows(const mavlink::Log& log, const VideoFrames& v, const ImportOptions& o,
                 std::vector<TelemetrySample>* rows, ImportSummary* summary) {
  if (log.attitudes.empty()) return Status::error(o.tlog_path + ": the log holds no ATTITUDE message");
  const mavlink::AttitudeMsg& a = log.attitudes.front();
  const int64_t start = log.unix_us(a.sysid, a.boot_ms, a.time_us) + std::llround(o.time_offset_s * 1e6);
  std::vector<int64_t> times;
  for (int64_t video_us : v.video_us) times.push_back(start + video_us);
  *rows = mavlink::telemetry_at(log, times);
  for (const TelemetrySample& r : *rows) summary->frames_without_telemetry += !r.is_finite();
  if (log.stats.crc_failures > 0)
    warn(summary, o.tlog_path + ": " + std::to_string(log.stats.crc_failures) + " frames failed their checksum (skipped)");
  return Status::ok_status();
}

Result<ImportSummary> import_video(const std::string& path, const std::string& out_dir, ImportKind kind,
                                   const ImportOptions& o) {
  ImportSummary summary;
  summary.kind = kind == ImportKind::kKlv ? "klv" : kind == ImportKind::kSrt ? "srt" : "tlog";
  // The telemetry files first: a bad one is an error before the video is decoded.
  std::optional<SrtTrack> srt;
  std::optional<mavlink::Log> log;
  if (kind == ImportKind::kSrt) {
    auto t = read_dji_srt(o.srt_path);
    if (!t.ok()) return t.status();
    srt = std::move(*t);
  } else if (kind == ImportKind::kTlog) {
    auto l = mavlink::read_tlog(o.tlog_path);
    if (!l.ok()) return l.status();
    log = std::move(*l);
  }
  VideoFrames v;
  auto files = read_video(path, kind == ImportKind::kKlv, out_dir, o, &v, &summary);
  if (!files.ok()) return files.status();
  std::vector<TelemetrySample> rows;
  Result<CameraCalibration> camera = Status::error("no camera");
  if (kind == ImportKind::kKlv) {
    camera = klv_rows(path, v, o, &rows, &summary);
  } else {
    const Status s = kind == ImportKind::kSrt ? srt_rows(*srt, v, o, &rows, &summary) : tlog_rows(*log, v, o, &rows, &summary);
    if (!s.ok()) return s;
    camera = camera_for(o, v.width, v.height, nullptr, path);
  }
  if (!camera.ok()) return camera.status();
  SceneInfo scene;
  scene.fps = v.fps;
  scene.uavs.resize(1);
  if (Status s = files->finish(rows, *camera, &scene.uavs[0]); !s.ok()) return s;
  const auto first = std::find_if(rows.begin(), rows.end(), [](const TelemetrySample& r) { return r.is_finite(); });
  if (first == rows.end()) warn(&summary, path + ": no frame has usable telemetry");
  if (first != rows.end()) scene.reference = {first->lat_deg, first->lon_deg, v.state.ground_m().value_or(0.0)};
  if (Status s = write_scene(out_dir, scene); !s.ok()) return s;
  summary.sources = 1;
  summary.frames = static_cast<int64_t>(rows.size());
  return summary;
}

}  // namespace

OptionProblems ImportOptions::check() const {
  return OptionProblems()
      .in_range("hfov_deg", hfov_deg, 0.0, 179.0)
      .in_range("crf", crf, 0, 51)
      .at_least("max_frames", max_frames, 0);
}

ImportKind import_kind_from(const std::string& source, const ImportOptions& o) {
  if (o.kind != ImportKind::kAuto) return o.kind;
  if (fs::is_directory(source)) return ImportKind::kPhotos;
  if (!o.srt_path.empty()) return ImportKind::kSrt;
  if (!o.tlog_path.empty()) return ImportKind::kTlog;
  return ImportKind::kKlv;
}

Result<ImportSummary> import_scene(const std::string& source, const std::string& out_dir, const ImportOptions& o) {
  if (Status s = o.check().status("import"); !s.ok()) return s;
  if (!fs::exists(source)) return Status::error(source + ": no such file or folder");
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Status::error(out_dir + ": cannot create (" + ec.message() + ")");
  const ImportKind kind = import_kind_from(source, o);
  if (kind == ImportKind::kPhotos) return import_photos(source, out_dir, o);
  if (fs::is_directory(source)) return Status::error(source + ": a folder, but --kind asks for a video");
  if (kind == ImportKind::kSrt && o.srt_path.empty()) return Status::error("import: --kind srt needs --srt FILE");
  if (kind == ImportKind::kTlog && o.tlog_path.empty()) return Status::error("import: --kind tlog needs --tlog FILE");
  return import_video(source, out_dir, kind, o);
}

}  // namespace skystitch
