// Time as a dependency: what waits, times out or groups by time reads a Clock it is given, so that
// tests drive it with a FakeClock instead of depending on how fast the machine is today.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>

namespace skystitch {

class Clock {
 public:
  virtual ~Clock() = default;
  // Microseconds on this clock's own scale; only differences between two readings mean anything.
  virtual int64_t now_us() const = 0;
};

// The machine's monotonic clock (never jumps with the wall clock).
class SteadyClock final : public Clock {
 public:
  int64_t now_us() const override {
    return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
  }
};

// A clock that moves only when told to; reads and moves may come from different threads.
class FakeClock final : public Clock {
 public:
  explicit FakeClock(int64_t start_us = 1'000'000) : now_(start_us) {}
  int64_t now_us() const override { return now_.load(); }
  void set_us(int64_t t) { now_.store(t); }
  void advance_us(int64_t dt) { now_.fetch_add(dt); }
  void advance_ms(double ms) { now_.fetch_add(static_cast<int64_t>(ms * 1000.0)); }

 private:
  std::atomic<int64_t> now_;
};

}  // namespace skystitch
