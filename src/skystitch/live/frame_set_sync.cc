#include "skystitch/live/frame_set_sync.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace skystitch {

OptionProblems SyncOptions::check() const {
  return OptionProblems()
      .above_at_most("fps", fps, 0.0, 1000.0)
      .in_range("tolerance_ms", tolerance_ms, 0.0, 10000.0)
      .in_range("max_wait_ms", max_wait_ms, 0.0, 60000.0)
      .above("missing_after_s", missing_after_s, 0.0)
      .above("max_lead_s", max_lead_s, 0.0)
      .at_least("resync_after_s", resync_after_s, 0.0)
      .in_range("startup_wait_s", startup_wait_s, 0.0, 3600.0);
}

FrameSetSynchronizer::FrameSetSynchronizer(size_t sources, SyncOptions options, const Clock& clock)
    : options_(std::move(options)), clock_(clock), sources_(sources) {
  options_.check().throw_if_invalid("FrameSetSynchronizer");
  if (sources == 0) throw std::invalid_argument("FrameSetSynchronizer: no sources");
  period_us_ = std::max<int64_t>(1, std::llround(1e6 / options_.fps));
  tolerance_us_ = options_.tolerance_ms > 0 ? static_cast<int64_t>(options_.tolerance_ms * 1000) : period_us_ / 2;
  wait_us_ = static_cast<int64_t>(options_.max_wait_ms * 1000);
  missing_us_ = static_cast<int64_t>(options_.missing_after_s * 1e6);
  resync_us_ = static_cast<int64_t>(options_.resync_after_s * 1e6);
  startup_us_ = static_cast<int64_t>(options_.startup_wait_s * 1e6);
  lead_ticks_ = std::max<int64_t>(1, std::llround(options_.max_lead_s * options_.fps));
}

// The grid instant of a capture time: instant k is at phase + k periods since the UNIX epoch, the
// phase set by the first frame. None off the grid, or for a time more than 1e12 periods from the
// epoch. In doubles (exact for times within 2^53 us): any 64-bit time a sender writes, however
// absurd, gives an answer and no overflow.
std::optional<int64_t> FrameSetSynchronizer::tick_of(int64_t t_us) const {
  const double rel = (static_cast<double>(t_us) - static_cast<double>(*phase_us_)) / static_cast<double>(period_us_);
  if (!(std::abs(rel) < 1e12)) return std::nullopt;
  const int64_t tick = std::llround(rel);
  const double grid = static_cast<double>(*phase_us_) + static_cast<double>(tick) * static_cast<double>(period_us_);
  if (std::abs(static_cast<double>(t_us) - grid) > static_cast<double>(tolerance_us_)) return std::nullopt;
  return tick;
}

// The lower median of the latest instant of every UAV heard within missing_after_s: with most UAVs
// agreeing, one UAV's clock cannot move it; with two that disagree, the earlier one.
std::optional<int64_t> FrameSetSynchronizer::consensus(int64_t now) const {
  std::vector<int64_t> latest;
  for (const Source& s : sources_)
    if (s.latest_tick && now - s.last_heard_us <= missing_us_) latest.push_back(*s.latest_tick);
  if (latest.empty()) return std::nullopt;
  const auto mid = latest.begin() + static_cast<std::ptrdiff_t>((latest.size() - 1) / 2);
  std::nth_element(latest.begin(), mid, latest.end());
  return *mid;
}

SyncVerdict FrameSetSynchronizer::add(size_t s, Arrival a) {
  Source& src = sources_.at(s);
  const int64_t now = a.arrival_us;
  src.heard = true;
  src.last_heard_us = now;
  if (!first_heard_us_) first_heard_us_ = now;
  if (!phase_us_) phase_us_ = ((a.packet.t_us % period_us_) + period_us_) % period_us_;
  const std::optional<int64_t> tick = tick_of(a.packet.t_us);
  if (!tick) {
    ++src.counts.off_grid;
    return SyncVerdict::kOffGrid;
  }
  src.latest_tick = *tick;
  const bool far_behind = last_tick_ && *tick < *last_tick_ - lead_ticks_;
  if (!far_behind) {
    src.behind_since_us.reset();
  } else if (!src.behind_since_us) {
    src.behind_since_us = now;
  }
  if (far_behind) reanchor_if_most_behind(now, nullptr);
  if (last_tick_ && *tick <= *last_tick_) {
    ++src.counts.late;
    src.off_timeline = *tick < *last_tick_ - lead_ticks_;
    return SyncVerdict::kLate;
  }
  const int64_t base = std::max(last_tick_.value_or(*tick), consensus(now).value_or(*tick));
  if (*tick > base + lead_ticks_) {
    ++src.counts.ahead;
    src.off_timeline = true;
    return SyncVerdict::kAhead;
  }
  Bucket& b = buckets_[*tick];
  if (b.frames.empty()) {
    b.frames.resize(sources_.size());
    b.first_arrival_us = now;
  }
  if (b.frames[s]) {
    ++src.counts.duplicate;
    return SyncVerdict::kDuplicate;
  }
  b.frames[s] = std::move(a);
  src.newest_tick = std::max(src.newest_tick, *tick);
  src.ever_admitted = true;
  src.last_admitted_us = now;
  src.off_timeline = false;
  ++src.counts.admitted;
  if (!first_arrival_us_) first_arrival_us_ = now;
  return SyncVerdict::kAdmitted;
}

// Most of the UAVs heard lately have been far behind the timeline for resync_after_s: their clocks
// moved back together, and the timeline follows them.
void FrameSetSynchronizer::reanchor_if_most_behind(int64_t now, SyncEvents* events) {
  if (!last_tick_) return;
  size_t heard = 0;
  std::vector<int64_t> behind;
  for (const Source& s : sources_) {
    if (!s.heard || now - s.last_heard_us > missing_us_) continue;
    ++heard;
    if (s.behind_since_us && now - *s.behind_since_us >= resync_us_ && s.latest_tick) behind.push_back(*s.latest_tick);
  }
  if (behind.empty() || behind.size() * 2 <= heard) return;
  const auto mid = behind.begin() + static_cast<std::ptrdiff_t>((behind.size() - 1) / 2);
  std::nth_element(behind.begin(), mid, behind.end());
  const int64_t anchor = *mid;
  pending_jump_us_ += (anchor - *last_tick_) * period_us_;
  if (events != nullptr) events->timeline_jump_us = pending_jump_us_, pending_jump_us_ = 0;
  last_tick_ = anchor - 1;
  for (auto it = buckets_.upper_bound(anchor + lead_ticks_); it != buckets_.end();) {
    it = buckets_.erase(it);  // sets of the old timeline
    ++sets_skipped_;
  }
  for (Source& s : sources_) {
    s.behind_since_us.reset();
    s.newest_tick = INT64_MIN;  // instants of the old timeline say nothing of the new one
  }
  ++timeline_jumps_;
}

// Sets further ahead of the consensus than max_lead_s never go out: their frames came from a UAV
// whose clock the others do not share (one that started first, before the others were heard).
void FrameSetSynchronizer::drop_sets_ahead(int64_t now) {
  const std::optional<int64_t> c = consensus(now);
  if (!c) return;
  const int64_t base = std::max(*c, last_tick_.value_or(*c));  // as for admitting a frame
  for (auto it = buckets_.upper_bound(base + lead_ticks_); it != buckets_.end();) {
    for (size_t k = 0; k < sources_.size(); ++k) {
      if (!it->second.frames[k]) continue;
      --sources_[k].counts.admitted;
      ++sources_[k].counts.ahead;
      sources_[k].off_timeline = true;
    }
    it = buckets_.erase(it);
  }
}

void FrameSetSynchronizer::update_liveness(int64_t now, SyncEvents* events) {
  for (size_t k = 0; k < sources_.size(); ++k) {
    Source& s = sources_[k];
    const bool live = s.ever_admitted && now - s.last_admitted_us <= missing_us_;
    if (s.live && !live) {
      s.was_missing = true;
      if (events != nullptr) events->went_missing.push_back(k);
    }
    if (!s.live && live && s.was_missing && events != nullptr) events->readmitted.push_back(k);
    s.live = live;
  }
}

// Every UAV waited for has delivered this instant or moved past it. Waited for: those sending on the
// timeline, and at the start those not heard from yet (their streams may still be opening).
bool FrameSetSynchronizer::complete(int64_t tick, const Bucket& b, bool starting) const {
  for (size_t k = 0; k < sources_.size(); ++k) {
    const Source& s = sources_[k];
    const bool waited = (s.live && !s.off_timeline) || (starting && !s.heard);
    if (waited && !b.frames[k] && s.newest_tick <= tick) return false;
  }
  return true;
}

// More than half the UAVs heard, or the start has waited long enough for them.
bool FrameSetSynchronizer::quorum(int64_t now) const {
  const auto heard = std::count_if(sources_.begin(), sources_.end(), [](const Source& s) { return s.heard; });
  return static_cast<size_t>(heard) * 2 > sources_.size() || (first_heard_us_ && now - *first_heard_us_ >= startup_us_);
}

std::optional<ReadySet> FrameSetSynchronizer::poll(SyncEvents* events) {
  const int64_t now = clock_.now_us();
  SyncEvents local;
  SyncEvents& ev = events != nullptr ? *events : local;
  ev = SyncEvents{};
  update_liveness(now, &ev);
  reanchor_if_most_behind(now, &ev);
  if (pending_jump_us_ != 0) ev.timeline_jump_us = pending_jump_us_, pending_jump_us_ = 0;
  drop_sets_ahead(now);
  // Bounded: at most max_lead_s of sets wait.
  while (static_cast<int64_t>(buckets_.size()) > lead_ticks_ + 2) {
    buckets_.erase(buckets_.begin());
    ++sets_skipped_;
  }
  if (!last_tick_ && !quorum(now)) return std::nullopt;  // the timeline starts on a majority
  const bool starting = first_arrival_us_ && now - *first_arrival_us_ < missing_us_;
  std::optional<int64_t> ready;
  for (const auto& [tick, b] : buckets_)
    if (complete(tick, b, starting) || now - b.first_arrival_us >= wait_us_) ready = tick;
  if (!ready) return std::nullopt;
  ReadySet out;
  out.tick = *ready;
  out.t_us = *phase_us_ + *ready * period_us_;
  out.frames = std::move(buckets_[*ready].frames);
  for (const Source& s : sources_) out.live.push_back(s.live);
  for (auto it = buckets_.begin(); it != buckets_.end() && it->first <= *ready;) {
    if (it->first < *ready) ++out.skipped;
    it = buckets_.erase(it);
  }
  sets_skipped_ += out.skipped;
  last_tick_ = *ready;
  return out;
}

}  // namespace skystitch
