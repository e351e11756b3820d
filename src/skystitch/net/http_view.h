// The ground station's browser view, an HTTP server on cpp-httplib serving
//   /             the page (web/index.html, compiled in): the live panorama and a per-UAV table
//   /frame.jpg    the latest panorama as JPEG (503 until the first one)
//   /stream.mjpg  the panorama as MJPEG (multipart/x-mixed-replace), one part per new frame
//   /status.json  the status the ground station last published (per UAV and per stage)
//   /map.jpg      with `ground --map`: the map as it grows, coarse (503 until its first keyframe)
// It binds to 127.0.0.1 unless told otherwise: the panorama of a surveillance flight is not for the
// whole network by default. Each connection serves one request with read and write timeouts; at
// most `max_clients` connections are served at once, and MJPEG streams may hold at most half of
// them (a further stream gets 503), so that the page and its status stay reachable.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "skystitch/station/frame_sink.h"
#include "skystitch/util/options.h"
#include "skystitch/util/status.h"

namespace httplib {
class Server;
}

namespace skystitch {

struct HttpViewOptions {
  std::string bind = "127.0.0.1";  // IPv4 address to listen on
  int port = 8080;                 // 0: any free port
  int max_clients = 16;            // connections served at once
  double timeout_s = 5.0;          // a connection's read and write timeout
  OptionProblems check() const;
};

class HttpView {
 public:
  ~HttpView();
  HttpView(const HttpView&) = delete;
  HttpView& operator=(const HttpView&) = delete;

  // Errors: the address is not IPv4, or cannot be bound. Ignores SIGPIPE for the process (a client
  // that goes away must cost its connection, not the station).
  static Result<std::unique_ptr<HttpView>> start(const HttpViewOptions& options);
  int port() const { return port_; }
  std::string url() const;

  void publish_frame(std::vector<uint8_t> jpeg);  // wakes MJPEG clients
  void publish_status(std::string json);
  void publish_map(std::vector<uint8_t> jpeg);
  int64_t requests() const { return requests_.load(); }
  void stop();  // ends every stream and the server; also done on destruction

 private:
  HttpView();
  void route();
  bool stream_part(int64_t* sent, std::string* part);

  HttpViewOptions options_;
  int port_ = 0;
  std::unique_ptr<httplib::Server> server_;
  std::thread listener_;
  std::atomic<bool> stopping_{false};
  std::atomic<int64_t> requests_{0};
  std::atomic<int> streams_{0};
  std::mutex mutex_;
  std::condition_variable changed_;
  std::shared_ptr<const std::vector<uint8_t>> jpeg_, map_jpeg_;
  int64_t frame_number_ = 0;
  std::string status_ = "{}";
};

// The view as a FrameSink: each panorama as JPEG (timed as "jpeg"), each record's live statistics
// ("live" of frames.jsonl's record) as the status.
std::unique_ptr<FrameSink> make_view_sink(HttpView* view, int jpeg_quality);

}  // namespace skystitch
