// A progress bar for long work, drawn on stderr. On a terminal it redraws one line; when stderr is
// a file or pipe it prints a plain line every 10 % so logs stay readable. Thread-safe.
#pragma once

#include <cstdint>
#include <mutex>
#include <string>

#include "skystitch/util/timer.h"

namespace skystitch {

class ProgressBar {
 public:
  // `total` units of work named `unit` ("frames"); `enabled` false makes it silent.
  ProgressBar(std::string label, int64_t total, std::string unit, bool enabled = true);
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  void advance(int64_t units = 1);
  void finish();  // draws the final state and a newline; also called by the destructor

 private:
  void draw(bool final_line);

  std::string label_;
  std::string unit_;
  int64_t total_;
  int64_t done_ = 0;
  bool enabled_;
  bool is_tty_;
  bool finished_ = false;
  int last_decile_ = -1;
  double last_draw_ms_ = -1e9;
  Stopwatch watch_;
  std::mutex mutex_;
};

}  // namespace skystitch
