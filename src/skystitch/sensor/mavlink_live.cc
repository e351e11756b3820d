#include "skystitch/sensor/mavlink_live.h"

#include <algorithm>

#include <spdlog/spdlog.h>

namespace skystitch::mavlink {

namespace {

// A placed time this far behind its reception means the sender's boot clock jumped back.
constexpr int64_t kClockJumpUs = 2'000'000;

template <class T>
concept HasBootTime = requires(T m) {
  m.boot_ms;
};

}  // namespace

int64_t LiveTelemetry::place(uint8_t sysid, uint32_t boot_ms, int64_t receive_us) {
  const int64_t offset = receive_us - static_cast<int64_t>(boot_ms) * 1000;
  auto it = offset_us_.find(sysid);
  if (it == offset_us_.end()) {
    it = offset_us_.emplace(sysid, offset).first;
  } else if (offset < it->second) {
    it->second = offset;  // a less-delayed message
  } else if (offset - it->second > kClockJumpUs) {
    if (clock_resets_++ == 0)
      spdlog::warn("MAVLink: system {}'s boot clock jumped {:.1f} s (a reboot?): its times are re-anchored",
                   sysid, (offset - it->second) / 1e6);
    it->second = offset;
  }
  return static_cast<int64_t>(boot_ms) * 1000 + it->second;
}

template <class T>
void LiveTelemetry::take(std::vector<T>* from, std::vector<T>* to, int64_t receive_us) {
  for (T& m : *from) {
    if constexpr (HasBootTime<T>) {
      m.time_us = m.boot_ms != 0 ? place(m.sysid, m.boot_ms, receive_us) : receive_us;
    } else {
      m.time_us = receive_us;
    }
    to->push_back(std::move(m));
  }
  from->clear();
}

void LiveTelemetry::feed(std::span<const uint8_t> bytes, int64_t receive_us) {
  parser_.feed(bytes, receive_us);
  take(&incoming_.heartbeats, &log_.heartbeats, receive_us);
  incoming_.system_times.clear();  // the sender's UNIX clock is not the node's: not used
  take(&incoming_.gps_raw, &log_.gps_raw, receive_us);
  take(&incoming_.attitudes, &log_.attitudes, receive_us);
  take(&incoming_.attitude_quaternions, &log_.attitude_quaternions, receive_us);
  take(&incoming_.positions, &log_.positions, receive_us);
  take(&incoming_.distances, &log_.distances, receive_us);
  take(&incoming_.captures, &log_.captures, receive_us);
  take(&incoming_.mounts, &log_.mounts, receive_us);
  take(&incoming_.gimbals, &log_.gimbals, receive_us);
  newest_us_ = std::max(newest_us_, receive_us);
  trim(newest_us_);
}

void LiveTelemetry::trim(int64_t now_us) {
  const int64_t oldest = now_us - history_us_;
  auto cut = [&](auto& v) {
    const auto first_kept =
        std::find_if(v.begin(), v.end(), [&](const auto& m) { return m.time_us >= oldest; });
    v.erase(v.begin(), first_kept);
  };
  cut(log_.heartbeats);
  cut(log_.gps_raw);
  cut(log_.attitudes);
  cut(log_.attitude_quaternions);
  cut(log_.positions);
  cut(log_.distances);
  cut(log_.captures);
  cut(log_.mounts);
  cut(log_.gimbals);
}

size_t LiveTelemetry::kept_messages() const {
  return log_.heartbeats.size() + log_.gps_raw.size() + log_.attitudes.size() +
         log_.attitude_quaternions.size() + log_.positions.size() + log_.distances.size() +
         log_.captures.size() + log_.mounts.size() + log_.gimbals.size();
}

std::optional<TelemetrySample> LiveTelemetry::at(int64_t t_us, int64_t max_gap_us) const {
  if (log_.attitudes.empty() && log_.positions.empty()) return std::nullopt;
  std::vector<TelemetrySample> rows = telemetry_at(log_, {t_us}, -1, max_gap_us);
  if (rows.empty()) return std::nullopt;
  rows[0].t_us = t_us;
  return rows[0];
}

}  // namespace skystitch::mavlink
