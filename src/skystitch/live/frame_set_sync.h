// Frame-set synchronisation of the live ground station: frames of several UAVs, arriving in any
// order over lossy links, grouped into capture-time frame sets.
//
// Frames are placed on a grid of the output frame rate by their capture time (the UAVs' clocks,
// GPS-disciplined); a frame more than the tolerance off every grid instant is off the grid. A set
// goes out when every UAV that is sending has delivered its frame for that instant (or moved past
// it), or `max_wait_ms` after its first frame arrived; when the pipeline is slower than the UAVs,
// the newest ready set goes out and older ones are skipped (counted). A UAV with no admitted frame
// for `missing_after_s` is missing: not waited for, and re-admitted by its next frame.
//
// The timeline is the synchroniser's own. Deadlines and liveness are measured on its clock (one the
// caller gives, so tests drive it), never on capture times, and capture times only say where a
// frame belongs: a frame at or behind the newest set that went out is late, and one more than
// `max_lead_s` ahead of both that set and the consensus of the UAVs (the lower median of each
// sending UAV's latest capture time) is refused as ahead. So one UAV stamping its frames far in the
// future, or far in the past, can neither advance nor stall the others' output: its frames are
// refused and it is not waited for. When most sending UAVs go far behind the timeline together
// for `resync_after_s` (a swarm whose clocks jumped back, a replay restarted), the timeline is
// re-anchored on them (counted and reported). Two UAVs that disagree are a tie, which the timeline
// already established keeps. The timeline starts on a majority: until more than half the UAVs have
// been heard (or `startup_wait_s` after the first frame), no set goes out, so a UAV that starts
// first, alone, cannot set it.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <vector>

#include "skystitch/station/frame_packet.h"
#include "skystitch/util/clock.h"
#include "skystitch/util/options.h"

namespace skystitch {

struct SyncOptions {
  double fps = 20.0;              // the grid: one instant per output frame
  double tolerance_ms = 0.0;      // a frame belongs to an instant this close (0: half a period)
  double max_wait_ms = 250.0;     // a set waits at most this long after its first frame for the others
  double missing_after_s = 1.0;   // a UAV with no admitted frame this long is missing
  double max_lead_s = 2.0;        // frames further ahead of the timeline are refused; also how much
                                  //   capture time of sets may wait
  double resync_after_s = 0.5;    // most UAVs far behind the timeline this long: it is re-anchored on them
  double startup_wait_s = 5.0;    // at the start, how long sets wait for more than half the UAVs to be heard
  OptionProblems check() const;
};

// A received frame, waiting for its set.
struct Arrival {
  FramePacket packet;
  int64_t arrival_us = 0;        // on the synchroniser's clock
  uint64_t capture_wall_us = 0;  // the UAV's wall clock at capture (for latency), 0: unknown
  double features_share = 1.0;   // share of its feature chunks that arrived
  double hfov_deg = 0.0;         // the fields of view its metadata gave, 0: none
  double vfov_deg = 0.0;
  double stream_fps = 0.0;       // its stream's frame rate, 0: unknown
};

enum class SyncVerdict {
  kAdmitted,
  kLate,       // at or behind the newest set that went out
  kOffGrid,    // its capture time is not within the tolerance of a grid instant
  kDuplicate,  // a frame of this UAV for that instant is already waiting
  kAhead,      // further ahead of the timeline than max_lead_s
};

struct SyncCounts {
  int64_t admitted = 0, late = 0, off_grid = 0, duplicate = 0, ahead = 0;
};

// A frame set ready to go out.
struct ReadySet {
  int64_t tick = 0;
  int64_t t_us = 0;                            // the grid instant's capture time
  std::vector<std::optional<Arrival>> frames;  // per UAV
  std::vector<char> live;                      // per UAV: sending (an admitted frame within missing_after_s)
  int64_t skipped = 0;                         // older ready sets passed over for this one
};

// What a poll() found besides the set.
struct SyncEvents {
  std::vector<size_t> went_missing;  // UAVs that had sent and now have not for missing_after_s
  std::vector<size_t> readmitted;    // UAVs missing before, sending again
  int64_t timeline_jump_us = 0;      // the timeline was re-anchored by this much capture time (0: not)
};

class FrameSetSynchronizer {
 public:
  FrameSetSynchronizer(size_t sources, SyncOptions options, const Clock& clock);

  // A frame of `source`, with its arrival time on the clock.
  SyncVerdict add(size_t source, Arrival frame);
  // The newest set that is ready now (complete, or past its deadline), if any; `events` receives
  // the liveness changes and a re-anchoring since the last poll.
  std::optional<ReadySet> poll(SyncEvents* events = nullptr);

  const SyncCounts& counts(size_t source) const { return sources_.at(source).counts; }
  bool live(size_t source) const { return sources_.at(source).live; }
  size_t waiting() const { return buckets_.size(); }  // sets waiting
  int64_t sets_skipped() const { return sets_skipped_; }
  int64_t timeline_jumps() const { return timeline_jumps_; }
  int64_t period_us() const { return period_us_; }
  // The capture time of the newest set that went out (none yet).
  std::optional<int64_t> timeline_us() const {
    if (!last_tick_) return std::nullopt;
    return *phase_us_ + *last_tick_ * period_us_;
  }

 private:
  struct Source {
    bool heard = false;              // any frame received
    int64_t last_heard_us = 0;       // on the clock
    bool ever_admitted = false;
    int64_t last_admitted_us = 0;
    int64_t newest_tick = INT64_MIN;  // newest admitted instant
    std::optional<int64_t> latest_tick;  // instant of the latest frame on the grid, admitted or not
    bool off_timeline = false;       // its latest frame was refused as ahead or far behind
    std::optional<int64_t> behind_since_us;  // far behind the timeline since then
    bool live = false;
    bool was_missing = false;  // it went missing once (its return is a re-admission)
    SyncCounts counts;
  };
  struct Bucket {
    std::vector<std::optional<Arrival>> frames;
    int64_t first_arrival_us = 0;
  };
  std::optional<int64_t> tick_of(int64_t t_us) const;
  std::optional<int64_t> consensus(int64_t now) const;
  void update_liveness(int64_t now, SyncEvents* events);
  void drop_sets_ahead(int64_t now);
  void reanchor_if_most_behind(int64_t now, SyncEvents* events);
  bool complete(int64_t tick, const Bucket& b, bool starting) const;
  bool quorum(int64_t now) const;

  SyncOptions options_;
  const Clock& clock_;
  int64_t period_us_, tolerance_us_, wait_us_, missing_us_, resync_us_, startup_us_, lead_ticks_;
  std::vector<Source> sources_;
  std::optional<int64_t> phase_us_;   // capture time of instant 0: the grid's phase, in [0, period)
  std::optional<int64_t> last_tick_;  // the newest set that went out
  std::optional<int64_t> first_arrival_us_, first_heard_us_;
  std::map<int64_t, Bucket> buckets_;
  int64_t sets_skipped_ = 0, timeline_jumps_ = 0;
  int64_t pending_jump_us_ = 0;
};

}  // namespace skystitch
