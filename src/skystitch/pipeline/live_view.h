// The ground station's browser view: a small HTTP/1.1 server (POSIX sockets, one thread per client,
// at most `max_clients`) serving
//   /             the page: the live panorama and a per-UAV status table, refreshed by script
//   /frame.jpg    the latest panorama as JPEG (503 until the first one)
//   /stream.mjpg  the panorama as MJPEG (multipart/x-mixed-replace), one part per new frame
//   /status.json  the status the ground station last published (per UAV and per stage)
// It binds to 127.0.0.1 unless told otherwise: the panorama of a surveillance flight is not for
// the whole network by default.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "skystitch/util/status.h"

namespace skystitch {

class LiveView {
 public:
  ~LiveView();
  LiveView(const LiveView&) = delete;
  LiveView& operator=(const LiveView&) = delete;

  // Port 0 picks a free port (port() says which). Errors: the address cannot be bound.
  static Result<std::unique_ptr<LiveView>> start(const std::string& bind_address, int port, int max_clients = 16);
  int port() const { return port_; }
  std::string url() const;

  void publish_frame(std::vector<uint8_t> jpeg);  // wakes MJPEG clients
  void publish_status(std::string json);
  int64_t requests() const { return requests_.load(); }
  void stop();  // closes the listening socket and every client; also done on destruction

 private:
  LiveView() = default;
  void accept_loop();
  void serve(int fd);

  std::string bind_;
  int port_ = 0;
  int listen_fd_ = -1;
  int max_clients_ = 16;
  std::atomic<bool> stopping_{false};
  std::atomic<int64_t> requests_{0};
  std::atomic<int> clients_{0};
  std::thread acceptor_;
  std::mutex mutex_;
  std::condition_variable changed_;
  struct Worker {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  std::vector<Worker> workers_;
  std::vector<int> client_fds_;
  std::shared_ptr<const std::vector<uint8_t>> jpeg_;
  int64_t frame_number_ = 0;
  std::string status_ = "{}";
};

}  // namespace skystitch
