// A UDP port a vehicle (or a ground control station forwarding it) sends MAVLink to: a thread
// receives the datagrams, stamps them with the node's wall clock and hands them to
// mavlink::LiveTelemetry. `udp://HOST:PORT` binds HOST (0.0.0.0 or empty: every interface; a
// multicast group: joined) at PORT. Hostile traffic (anything that is not MAVLink, bursts, huge
// datagrams) is skipped and counted by the parser; the thread never stops on what arrives.
#pragma once

#include <atomic>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "skystitch/sensor/mavlink_live.h"
#include "skystitch/util/status.h"

namespace skystitch {

class MavlinkUdpListener {
 public:
  ~MavlinkUdpListener();
  MavlinkUdpListener(const MavlinkUdpListener&) = delete;
  MavlinkUdpListener& operator=(const MavlinkUdpListener&) = delete;

  // Errors: a URL that is not udp://HOST:PORT, a host that does not resolve, a port in use.
  static Result<std::unique_ptr<MavlinkUdpListener>> open(const std::string& url);
  // The telemetry at `t_us` on the wall clock (us since 1970); nullopt before any message.
  std::optional<TelemetrySample> at(int64_t t_us) const;
  int port() const { return port_; }  // the bound port (the one asked for, or the system's for 0)
  int64_t datagrams() const { return datagrams_.load(); }
  mavlink::Stats stats() const;

 private:
  MavlinkUdpListener() = default;
  void run();

  int fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> datagrams_{0};
  mutable std::mutex mutex_;
  mavlink::LiveTelemetry telemetry_;
  std::thread thread_;
};

}  // namespace skystitch
