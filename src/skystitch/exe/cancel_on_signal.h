// While alive, the given signals (SIGINT, SIGTERM) set a flag that a long run polls to stop
// cleanly; the previous handlers come back on destruction. One at a time (the flag is global, as a
// signal handler needs).
#pragma once

#include <atomic>
#include <csignal>
#include <initializer_list>
#include <utility>
#include <vector>

namespace skystitch {

class CancelOnSignal {
 public:
  explicit CancelOnSignal(std::initializer_list<int> signals) {
    flag().store(false);
    for (int s : signals) previous_.emplace_back(s, std::signal(s, &on_signal));
  }
  ~CancelOnSignal() {
    for (const auto& [s, handler] : previous_) std::signal(s, handler);
  }
  CancelOnSignal(const CancelOnSignal&) = delete;
  CancelOnSignal& operator=(const CancelOnSignal&) = delete;
  const std::atomic<bool>* cancelled() const { return &flag(); }

 private:
  static std::atomic<bool>& flag() {
    static std::atomic<bool> f{false};
    return f;
  }
  static void on_signal(int) { flag().store(true); }
  std::vector<std::pair<int, void (*)(int)>> previous_;
};

}  // namespace skystitch
