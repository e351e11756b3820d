// `skystitch import`: a scene directory (docs/FORMATS.md) from real drone data, so that stitch,
// eval, bench and the UAV node take it like a simulated one:
//  - a video with an embedded KLV stream (MISB ST 0601 from any sender, or EG 0104): every frame's
//    telemetry from the KLV unit it carries (or the last one before it), the camera from the fields
//    of view, the line of sight as an absolute gimbal;
//  - a video plus a DJI SRT file, or a video plus a MAVLink .tlog: telemetry at each frame's time
//    (video time for SRT, UNIX time for the tlog: the video's start plus --time-offset);
//  - a folder of photos with EXIF/XMP: one source whose frames are the photos in capture order, or
//    (as_sources) every photo its own source at one instant.
// The video is re-encoded to H.264 (one frame per telemetry row); nothing is guessed: a frame
// without telemetry gets a row marked invalid and is counted.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "skystitch/util/enum_names.h"
#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace skystitch {

enum class ImportKind { kAuto, kKlv, kSrt, kTlog, kPhotos };
inline constexpr EnumName<ImportKind> kImportKindNames[] = {{ImportKind::kAuto, "auto"},
                                                            {ImportKind::kKlv, "klv"},
                                                            {ImportKind::kSrt, "srt"},
                                                            {ImportKind::kTlog, "tlog"},
                                                            {ImportKind::kPhotos, "photos"}};

struct ImportOptions {
  ImportKind kind = ImportKind::kAuto;  // auto: a folder is photos, a video with --srt/--tlog those, else KLV
  std::string srt_path;                 // video + DJI SRT
  std::string tlog_path;                // video + MAVLink telemetry log
  std::string calibration_path;         // the camera's calibration (camera.yaml); else from the source
  double hfov_deg = 0.0;                // else: the video's horizontal field of view (SRT, tlog)
  double time_offset_s = 0.0;           // tlog: the video's first frame in UNIX seconds minus the log's
                                        //   first message time; SRT: added to the video time
  bool as_sources = false;              // photos: every photo its own source at one instant
  int crf = 18;                         // x264 quality of the re-encoded videos
  int max_frames = 0;                   // videos: at most this many frames, 0 = all
  bool progress = true;
  OptionProblems check() const;
};

struct ImportSummary {
  std::string kind;                     // what was imported: "klv", "srt", "tlog", "photos"
  int sources = 0;
  int64_t frames = 0;
  int64_t frames_without_telemetry = 0;  // rows written invalid
  int64_t frames_held = 0;              // KLV: frames that took the last unit before them
  std::vector<std::string> warnings;    // each also logged
};

ImportKind import_kind_from(const std::string& source, const ImportOptions& options);
Result<ImportSummary> import_scene(const std::string& source, const std::string& out_dir, const ImportOptions& options);

}  // namespace skystitch
