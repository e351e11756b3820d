// The frame-set synchroniser on a fake clock: complete sets, deadlines, late, duplicate,
// out-of-order and off-grid frames, a UAV that goes missing and is re-admitted, skipping to the
// newest set, jumps of the station's clock and of the UAVs' clocks, and UAVs whose clocks lie.
#include "skystitch/live/frame_set_sync.h"

#include <limits>

#include <gtest/gtest.h>

namespace skystitch {
namespace {

constexpr int64_t kT0 = 1767225600000000LL;  // 2026-01-01, on the 50 ms grid
constexpr int64_t kPeriod = 50000;
constexpr int64_t kHour = 3600LL * 1000000LL;

class Sync : public ::testing::Test {
 protected:
  void make(size_t sources, SyncOptions o = {}) { sync_ = std::make_unique<FrameSetSynchronizer>(sources, o, clock_); }
  // Source s sends its frame of instant k (its capture clock offset by `skew_us`) now.
  SyncVerdict send(size_t s, int64_t k, int64_t skew_us = 0) {
    Arrival a;
    a.packet.frame = k;
    a.packet.t_us = kT0 + k * kPeriod + skew_us;
    a.arrival_us = clock_.now_us();
    return sync_->add(s, std::move(a));
  }
  std::optional<ReadySet> poll() { return sync_->poll(&events_); }
  static int present(const ReadySet& r) {
    int n = 0;
    for (const auto& f : r.frames) n += f.has_value();
    return n;
  }
  FakeClock clock_{5'000'000};
  std::unique_ptr<FrameSetSynchronizer> sync_;
  SyncEvents events_;
};

TEST_F(Sync, ACompleteSetGoesOutAtOnceAndOnlyThen) {
  make(3);
  for (int64_t k = 0; k < 5; ++k) {
    EXPECT_EQ(send(0, k), SyncVerdict::kAdmitted);
    EXPECT_EQ(send(1, k, 1500), SyncVerdict::kAdmitted);  // 1.5 ms of clock difference: the same instant
    EXPECT_FALSE(poll()) << "waits for the third UAV";
    EXPECT_EQ(send(2, k, -800), SyncVerdict::kAdmitted);
    const auto r = poll();
    ASSERT_TRUE(r) << k;
    EXPECT_EQ(r->tick, (kT0 / kPeriod) + k);
    EXPECT_EQ(r->t_us, kT0 + k * kPeriod);
    EXPECT_EQ(present(*r), 3);
    EXPECT_EQ(r->skipped, 0);
    EXPECT_EQ(r->frames[1]->packet.frame, k);
    clock_.advance_ms(50);
  }
  EXPECT_EQ(sync_->sets_skipped(), 0);
  EXPECT_EQ(sync_->waiting(), 0u);
}

TEST_F(Sync, AnIncompleteSetGoesOutAtItsDeadline) {
  make(3);
  for (size_t s = 0; s < 3; ++s) send(s, 0);
  ASSERT_TRUE(poll());
  clock_.advance_ms(50);
  send(0, 1);
  send(1, 1);  // UAV 2's frame of instant 1 is lost
  clock_.advance_ms(249);
  EXPECT_FALSE(poll());
  clock_.advance_ms(1);  // 250 ms after the set's first frame
  const auto r = poll();
  ASSERT_TRUE(r);
  EXPECT_EQ(present(*r), 2);
  EXPECT_FALSE(r->frames[2]);
  // Its frame arriving now is late: counted, and the next set is not held up by it.
  EXPECT_EQ(send(2, 1), SyncVerdict::kLate);
  EXPECT_EQ(sync_->counts(2).late, 1);
  for (size_t s = 0; s < 3; ++s) send(s, 2);
  const auto next = poll();
  ASSERT_TRUE(next);
  EXPECT_EQ(present(*next), 3);
}

TEST_F(Sync, DuplicateOutOfOrderAndOffGridFrames) {
  SyncOptions o;
  o.tolerance_ms = 10;  // (the default, half a period, puts every capture time on some instant)
  make(2, o);
  send(0, 0);
  send(1, 0);
  ASSERT_TRUE(poll());
  // UAV 0's frames of instants 2 and 1 arrive in that order, and instant 2 twice.
  EXPECT_EQ(send(0, 2), SyncVerdict::kAdmitted);
  EXPECT_EQ(send(0, 1), SyncVerdict::kAdmitted);
  Arrival again;
  again.packet.frame = 999;
  again.packet.t_us = kT0 + 2 * kPeriod;
  again.arrival_us = clock_.now_us();
  EXPECT_EQ(sync_->add(0, std::move(again)), SyncVerdict::kDuplicate);
  EXPECT_EQ(send(1, 1, 26000), SyncVerdict::kOffGrid);  // 26 ms after instant 1: 24 ms from instant 2
  EXPECT_EQ(send(1, 1), SyncVerdict::kAdmitted);
  auto r = poll();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->frames[0]->packet.frame, 1);  // instant 1 first: UAV 1 has not sent 2 yet
  EXPECT_EQ(send(1, 2), SyncVerdict::kAdmitted);
  r = poll();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->frames[0]->packet.frame, 2);  // the first frame of instant 2 was kept
  EXPECT_EQ(sync_->counts(0).duplicate, 1);
  EXPECT_EQ(sync_->counts(1).off_grid, 1);
}

TEST_F(Sync, AMissingUavIsNotWaitedForAndIsReadmittedByItsNextFrame) {
  make(3);
  int64_t k = 0;
  for (; k < 4; ++k) {
    for (size_t s = 0; s < 3; ++s) send(s, k);
    ASSERT_TRUE(poll());
    clock_.advance_ms(50);
  }
  // UAV 2 goes silent: each set waits for it until its deadline, while UAV 2 counts as sending.
  int held = 0;
  for (; events_.went_missing.empty(); ++k) {
    ASSERT_LT(k, 60) << "never marked missing";
    send(0, k);
    send(1, k);
    if (!poll()) ++held;
    clock_.advance_ms(50);
    while (sync_->waiting() > 0 && !poll()) clock_.advance_ms(10);
  }
  EXPECT_EQ(events_.went_missing, std::vector<size_t>{2});
  EXPECT_GE(held, 3);  // a second of frame sets held to their 250 ms deadline
  EXPECT_FALSE(sync_->live(2));
  // Missing: the other two's set goes out at once.
  send(0, k);
  send(1, k);
  auto r = poll();
  ASSERT_TRUE(r);
  EXPECT_FALSE(r->live[2]);
  EXPECT_EQ(present(*r), 2);
  ++k;
  clock_.advance_ms(50);
  // Back: re-admitted by its next frame, and waited for again.
  send(2, k);
  send(0, k);
  EXPECT_FALSE(poll()) << "UAV 1 is still waited for";
  EXPECT_EQ(events_.readmitted, std::vector<size_t>{2});
  EXPECT_TRUE(sync_->live(2));
  send(1, k);
  r = poll();
  ASSERT_TRUE(r);
  EXPECT_EQ(present(*r), 3);
  ++k;
  send(0, k);
  send(1, k);
  EXPECT_FALSE(poll()) << "UAV 2 is waited for again";
}

TEST_F(Sync, ASlowPipelineSkipsToTheNewestReadySet) {
  make(2);
  for (int64_t k = 0; k < 5; ++k) {
    send(0, k);
    send(1, k);
    clock_.advance_ms(50);
  }
  const auto r = poll();
  ASSERT_TRUE(r);
  EXPECT_EQ(r->t_us, kT0 + 4 * kPeriod);
  EXPECT_EQ(r->skipped, 4);
  EXPECT_EQ(sync_->sets_skipped(), 4);
  EXPECT_EQ(send(0, 3), SyncVerdict::kLate);
}

TEST_F(Sync, AJumpOfTheStationClockExpiresTheWaitingSetsAndTheUavsComeBack) {
  make(2);
  send(0, 0);
  send(1, 0);
  ASSERT_TRUE(poll());
  send(0, 1);  // waiting for UAV 1
  clock_.advance_us(10'000'000);  // the station stalled (or its clock jumped) 10 s
  const auto r = poll();
  ASSERT_TRUE(r);
  EXPECT_EQ(present(*r), 1);
  EXPECT_EQ(events_.went_missing, (std::vector<size_t>{0, 1}));
  // The UAVs' next frames (their capture clocks went on) re-admit them; output continues.
  send(0, 200);
  send(1, 200);
  const auto after = poll();
  ASSERT_TRUE(after);
  EXPECT_EQ(present(*after), 2);
  EXPECT_EQ(after->t_us, kT0 + 200 * kPeriod);
}

// The attack that froze the station: one sender stamping its frames an hour ahead made every other
// frame late. Now its frames are refused as ahead, it is not waited for, and the others' sets go
// out on time with their own capture times.
TEST_F(Sync, AUavStampingTheFutureCanNeitherAdvanceNorStallTheOthers) {
  make(3);
  for (int64_t k = 0; k < 40; ++k) {
    send(0, k);
    send(1, k);
    if (k >= 5) {
      EXPECT_EQ(send(2, k, kHour), SyncVerdict::kAhead) << k;
    } else {
      send(2, k);
    }
    const auto r = poll();
    ASSERT_TRUE(r) << "instant " << k << " was held up";
    EXPECT_EQ(r->t_us, kT0 + k * kPeriod);
    EXPECT_EQ(present(*r), k >= 5 ? 2 : 3);
    clock_.advance_ms(50);
  }
  EXPECT_EQ(sync_->counts(2).ahead, 35);
  EXPECT_EQ(sync_->sets_skipped(), 0);
  EXPECT_EQ(sync_->timeline_jumps(), 0);
}

TEST_F(Sync, AUavStampingThePastIsLateAndStallsNothing) {
  make(3);
  for (int64_t k = 0; k < 40; ++k) {
    send(0, k);
    send(1, k);
    send(2, k, k >= 5 ? -kHour : 0);
    const auto r = poll();
    ASSERT_TRUE(r) << k;
    EXPECT_EQ(r->t_us, kT0 + k * kPeriod);
    clock_.advance_ms(50);
  }
  EXPECT_GE(sync_->counts(2).late, 34);
  EXPECT_EQ(sync_->timeline_jumps(), 0);
}

TEST_F(Sync, TwoUavsThatDisagreeKeepTheEstablishedTimeline) {
  make(2);
  for (int64_t k = 0; k < 30; ++k) {
    send(0, k);
    const SyncVerdict v = send(1, k, k >= 3 ? (k % 2 ? kHour : -kHour) : 0);
    if (k >= 3) {
      EXPECT_NE(v, SyncVerdict::kAdmitted) << k;
    }
    const auto r = poll();
    ASSERT_TRUE(r) << k;
    EXPECT_EQ(r->t_us, kT0 + k * kPeriod);
    clock_.advance_ms(50);
  }
  EXPECT_EQ(sync_->timeline_jumps(), 0);
}

// A sender that starts first with a clock an hour ahead, alone: no set goes out until most UAVs are
// heard, so it never sets the timeline, however long the others take to start (within the startup
// wait).
TEST_F(Sync, AForgedSenderAloneAtTheStartDoesNotSetTheTimeline) {
  make(3);
  for (int64_t k = 0; k < 60; ++k) {  // 3 s alone
    EXPECT_NE(send(2, k, kHour), SyncVerdict::kAhead) << "nothing says it is wrong yet";
    clock_.advance_ms(50);
    EXPECT_FALSE(poll()) << k;
  }
  send(0, 60);  // one more UAV: a majority heard
  int out = 0;
  for (int64_t k = 60; k < 100; ++k) {
    if (k > 60) send(0, k);
    send(1, k);
    send(2, k, kHour);
    if (auto r = poll()) {
      EXPECT_LT(r->t_us, kT0 + kHour / 2) << k;
      EXPECT_FALSE(r->frames[2]) << k;
      ++out;
    }
    clock_.advance_ms(50);
  }
  EXPECT_EQ(sync_->timeline_jumps(), 0);
  EXPECT_GE(out, 39);
  // Its sets still waiting were dropped as ahead (the older ones had been passed over already).
  EXPECT_EQ(sync_->counts(2).ahead, 40 + 42);
  EXPECT_EQ(sync_->counts(2).admitted + sync_->counts(2).ahead, 100);
}

// Only one UAV of three sends: the start waits startup_wait_s for more, then goes on with it.
TEST_F(Sync, ALoneUavGoesOutAfterTheStartupWait) {
  SyncOptions o;
  o.startup_wait_s = 2.0;
  make(3, o);
  int64_t first_out_ms = -1;
  for (int64_t k = 0; k < 60 && first_out_ms < 0; ++k) {
    send(0, k);
    if (poll()) first_out_ms = k * 50;
    clock_.advance_ms(50);
  }
  EXPECT_EQ(first_out_ms, 2000);
}

// When the others take longer than the startup wait, the lone forged sender owns the timeline
// until they arrive: most UAVs far behind it for resync_after_s re-anchor it on them.
TEST_F(Sync, AForgedFirstSenderIsOutvotedByTheOthers) {
  SyncOptions o;
  o.startup_wait_s = 1.0;
  make(3, o);
  for (int64_t k = 0; k < 30; ++k) {
    send(2, k, kHour);
    clock_.advance_ms(50);
    poll();
  }
  ASSERT_TRUE(sync_->timeline_us());
  EXPECT_GT(*sync_->timeline_us(), kT0 + kHour / 2) << "it went out alone after the startup wait";
  int64_t jump = 0;
  int out = 0;
  for (int64_t k = 30; k < 70; ++k) {
    send(0, k);
    send(1, k);
    send(2, k, kHour);
    if (auto r = poll()) {
      if (r->t_us < kT0 + kHour / 2) ++out;
    }
    jump += events_.timeline_jump_us;
    clock_.advance_ms(50);
  }
  EXPECT_EQ(sync_->timeline_jumps(), 1);
  EXPECT_NEAR(static_cast<double>(jump), -static_cast<double>(kHour), 1e6);
  EXPECT_GE(out, 25);  // the honest sets after the half second it takes
  EXPECT_GT(sync_->counts(2).ahead, 25);
}

// The same sender first by a few milliseconds: its set never goes out, so the timeline is never
// its own.
TEST_F(Sync, AForgedSenderFirstByAMomentNeverOwnsTheTimeline) {
  make(3);
  EXPECT_EQ(send(2, 0, kHour), SyncVerdict::kAdmitted);  // alone: nothing says it is wrong yet
  clock_.advance_ms(20);
  EXPECT_FALSE(poll());
  send(0, 0);
  send(1, 0);
  for (int64_t k = 0; k < 30; ++k) {
    if (k > 0) {
      send(0, k);
      send(1, k);
      EXPECT_EQ(send(2, k, kHour), SyncVerdict::kAhead) << k;
    }
    const auto r = poll();
    ASSERT_TRUE(r) << k;
    EXPECT_EQ(r->t_us, kT0 + k * kPeriod);
    EXPECT_EQ(present(*r), 2);
    clock_.advance_ms(50);
  }
  EXPECT_EQ(sync_->timeline_jumps(), 0);
  EXPECT_EQ(sync_->counts(2).ahead, 30);  // its first frame's set was dropped too
  EXPECT_EQ(sync_->waiting(), 0u);
}

TEST_F(Sync, TheWholeSwarmsClockJumpingIsFollowed) {
  make(3);
  int64_t k = 0;
  for (; k < 10; ++k) {
    for (size_t s = 0; s < 3; ++s) send(s, k);
    ASSERT_TRUE(poll());
    clock_.advance_ms(50);
  }
  // Forward by a minute, together: followed as soon as most UAVs are there (the first UAV to jump
  // is ahead of the others for a moment), and the sets between are never made.
  for (size_t s = 0; s < 3; ++s) EXPECT_EQ(send(s, k + 1200), s < 1 ? SyncVerdict::kAhead : SyncVerdict::kAdmitted) << s;
  ASSERT_TRUE(poll());
  clock_.advance_ms(50);
  for (++k; k < 20; ++k) {
    for (size_t s = 0; s < 3; ++s) EXPECT_EQ(send(s, k + 1200), SyncVerdict::kAdmitted);
    const auto r = poll();
    ASSERT_TRUE(r);
    EXPECT_EQ(r->t_us, kT0 + (k + 1200) * kPeriod);
    EXPECT_EQ(present(*r), 3);
    clock_.advance_ms(50);
  }
  // Back by ten minutes: re-anchored after resync_after_s, counted.
  int out = 0;
  for (; k < 50; ++k) {
    for (size_t s = 0; s < 3; ++s) send(s, k - 12000);
    if (auto r = poll()) out += r->t_us == kT0 + (k - 12000) * kPeriod;
    clock_.advance_ms(50);
  }
  EXPECT_EQ(sync_->timeline_jumps(), 1);
  EXPECT_GE(out, 18);
}

TEST_F(Sync, AbsurdCaptureTimesAreRefusedWithoutOverflow) {
  make(2);
  send(0, 0);
  send(1, 0);
  ASSERT_TRUE(poll());
  for (int64_t t : {std::numeric_limits<int64_t>::max(), std::numeric_limits<int64_t>::min(), int64_t{0},
                    int64_t{-1}}) {
    Arrival a;
    a.packet.t_us = t;
    a.arrival_us = clock_.now_us();
    const SyncVerdict v = sync_->add(1, std::move(a));
    EXPECT_NE(v, SyncVerdict::kAdmitted) << t;
  }
  send(0, 1);
  send(1, 1);
  const auto r = poll();
  ASSERT_TRUE(r);
  EXPECT_EQ(present(*r), 2);
}

TEST_F(Sync, OptionsNameTheField) {
  SyncOptions o;
  o.fps = 0;
  EXPECT_EQ(o.check().message(), "fps = 0: must be in (0, 1000]");
  EXPECT_THROW(FrameSetSynchronizer(2, o, clock_), std::invalid_argument);
}

}  // namespace
}  // namespace skystitch
