// What video_writer.cc and video_reader.cc share of FFmpeg (internal to io/).
#pragma once

#include <mutex>
#include <string>

extern "C" {
#include <libavutil/error.h>
#include <libavutil/log.h>
}

namespace skystitch::ffmpeg {

// FFmpeg's own log goes to stderr at its default level (info), and a lossy live stream makes its
// decoder print a line per damaged slice: keep only fatal messages. What goes wrong reaches the
// user through our Status messages and counters (corrupt_packets(), damaged frames).
inline void quiet_logging() {
  static std::once_flag once;
  std::call_once(once, [] { av_log_set_level(AV_LOG_FATAL); });
}

inline std::string error_text(int code) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(code, buf, sizeof(buf));
  return buf;
}

}  // namespace skystitch::ffmpeg
