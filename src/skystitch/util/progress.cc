#include "skystitch/util/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

namespace skystitch {

ProgressBar::ProgressBar(std::string label, int64_t total, std::string unit, bool enabled)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(std::max<int64_t>(total, 1)),
      enabled_(enabled),
      is_tty_(isatty(STDERR_FILENO) != 0) {}

ProgressBar::~ProgressBar() { finish(); }

void ProgressBar::advance(int64_t units) {
  std::lock_guard<std::mutex> lock(mutex_);
  done_ = std::min(done_ + units, total_);
  draw(false);
}

void ProgressBar::finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  finished_ = true;
  draw(true);
}

void ProgressBar::draw(bool final_line) {
  if (!enabled_) return;
  const double now_ms = watch_.elapsed_ms();
  const double fraction = static_cast<double>(done_) / static_cast<double>(total_);
  const int decile = static_cast<int>(fraction * 10.0);
  if (!final_line) {
    if (is_tty_ && now_ms - last_draw_ms_ < 100.0) return;  // at most 10 redraws a second
    if (!is_tty_ && decile == last_decile_) return;
  }
  last_draw_ms_ = now_ms;
  last_decile_ = decile;
  const double elapsed_s = now_ms * 1e-3;
  const double rate = elapsed_s > 0 ? static_cast<double>(done_) / elapsed_s : 0.0;
  const double eta_s = rate > 0 ? static_cast<double>(total_ - done_) / rate : 0.0;
  char tail[160];
  std::snprintf(tail, sizeof(tail), " %3.0f%% %lld/%lld %s, %.1f %s/s, %s %.0f s", fraction * 100.0,
                static_cast<long long>(done_), static_cast<long long>(total_), unit_.c_str(), rate,
                unit_.c_str(), final_line ? "took" : "ETA", final_line ? elapsed_s : eta_s);
  if (is_tty_) {
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(fraction * kWidth);
    std::string bar(static_cast<size_t>(filled), '=');
    if (filled < kWidth) bar += '>';
    bar.resize(kWidth, ' ');
    std::fprintf(stderr, "\r%s [%s]%s%s", label_.c_str(), bar.c_str(), tail, final_line ? "\n" : "");
  } else {
    std::fprintf(stderr, "%s%s\n", label_.c_str(), tail);
  }
  std::fflush(stderr);
}

}  // namespace skystitch
