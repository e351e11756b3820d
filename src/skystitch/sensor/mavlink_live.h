// MAVLink telemetry received live (a UDP port, a serial line): what a UAV node pairs with the
// frames it reads. The vehicle's clock is not the node's: each message that carries the sender's
// boot time is placed on the node's clock by the smallest (reception time - boot time) seen from
// that sender (the least-delayed message), so link jitter does not shake the times; messages
// without a boot time keep their reception time. A sender whose clock jumps (a reboot) is
// re-anchored. Only the last `history_s` of messages are kept (a long flight's memory stays flat).
// Driven by its caller's times: no clock and no socket here (net/mavlink_udp.h listens on a port).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <span>

#include "skystitch/sensor/mavlink.h"

namespace skystitch::mavlink {

class LiveTelemetry {
 public:
  explicit LiveTelemetry(double history_s = 30.0) : history_us_(static_cast<int64_t>(history_s * 1e6)) {}
  // Bytes as they arrived at `receive_us` (us since 1970 on the node's clock).
  void feed(std::span<const uint8_t> bytes, int64_t receive_us);
  // The telemetry at `t_us` on the node's clock (mavlink::telemetry_at's interpolation and gaps);
  // nullopt before the first message.
  std::optional<TelemetrySample> at(int64_t t_us, int64_t max_gap_us = 500000) const;
  const Stats& stats() const { return incoming_.stats; }
  int64_t clock_resets() const { return clock_resets_; }  // senders re-anchored (reboots)
  size_t kept_messages() const;                           // in the history

 private:
  template <class T>
  void take(std::vector<T>* from, std::vector<T>* to, int64_t receive_us);
  int64_t place(uint8_t sysid, uint32_t boot_ms, int64_t receive_us);
  void trim(int64_t now_us);

  int64_t history_us_;
  Log incoming_;  // the parser's output before it is placed on the node's clock; keeps the counts
  StreamParser parser_{&incoming_};
  Log log_;  // placed, without SYSTEM_TIME: Log::unix_us() returns the placed times
  std::map<uint8_t, int64_t> offset_us_;  // per sender: node time - boot time
  int64_t clock_resets_ = 0;
  int64_t newest_us_ = 0;
};

}  // namespace skystitch::mavlink
