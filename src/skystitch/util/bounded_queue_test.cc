#include "skystitch/util/bounded_queue.h"

#include <atomic>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace skystitch {
namespace {

TEST(BoundedQueue, KeepsOrderAndCountsDepth) {
  BoundedQueue<int> q(4, DropPolicy::kDropOldest);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(q.push(i), PushResult::kQueued);
  EXPECT_EQ(q.size(), 3u);
  EXPECT_EQ(*q.try_pop(), 0);
  EXPECT_EQ(*q.pop(), 1);
  const QueueStats s = q.stats();
  EXPECT_EQ(s.capacity, 4u);
  EXPECT_EQ(s.depth, 1u);
  EXPECT_EQ(s.max_depth, 3u);
  EXPECT_EQ(s.pushed, 3);
  EXPECT_EQ(s.popped, 2);
  EXPECT_EQ(s.dropped, 0);
}

TEST(BoundedQueue, DropOldestKeepsTheNewestItems) {
  BoundedQueue<int> q(3, DropPolicy::kDropOldest);
  for (int i = 0; i < 3; ++i) q.push(i);
  EXPECT_EQ(q.push(3), PushResult::kQueuedDropped);
  EXPECT_EQ(q.push(4), PushResult::kQueuedDropped);
  EXPECT_EQ(q.drain(), (std::vector<int>{2, 3, 4}));
  EXPECT_EQ(q.stats().dropped, 2);
  EXPECT_EQ(q.stats().max_depth, 3u);
}

TEST(BoundedQueue, DropNewestRefusesWhenFull) {
  BoundedQueue<int> q(2, DropPolicy::kDropNewest);
  q.push(0);
  q.push(1);
  EXPECT_EQ(q.push(2), PushResult::kRefused);
  EXPECT_EQ(q.drain(), (std::vector<int>{0, 1}));
  EXPECT_EQ(q.stats().dropped, 1);
  EXPECT_EQ(q.push(3), PushResult::kQueued);  // room again after the drain
}

TEST(BoundedQueue, CloseWakesAWaitingConsumerAndHandsOutWhatIsLeft) {
  BoundedQueue<std::string> q(8, DropPolicy::kDropOldest);
  std::atomic<bool> woke{false};
  std::optional<std::string> got = std::string("unset");
  std::thread consumer([&] {
    got = q.pop();  // blocks: nothing queued yet
    woke = true;
  });
  q.close();
  consumer.join();
  EXPECT_TRUE(woke.load());
  EXPECT_FALSE(got.has_value());
  EXPECT_EQ(q.push("late"), PushResult::kRefused);

  BoundedQueue<int> left(8, DropPolicy::kDropOldest);
  left.push(7);
  left.close();
  EXPECT_EQ(*left.pop(), 7);  // closed, but not empty
  EXPECT_FALSE(left.pop().has_value());
  EXPECT_FALSE(left.pop_for(std::chrono::milliseconds(1)).has_value());
}

TEST(BoundedQueue, CloseReleasesABlockedProducer) {
  BoundedQueue<int> q(1, DropPolicy::kBlock);
  q.push(1);
  std::atomic<int> result{-1};
  std::thread producer([&] { result = static_cast<int>(q.push(2)); });  // waits for room
  q.close();
  producer.join();
  EXPECT_EQ(result.load(), static_cast<int>(PushResult::kRefused));
}

TEST(BoundedQueue, BlockingPolicyLosesNothingBetweenThreads) {
  BoundedQueue<int> q(4, DropPolicy::kBlock);
  constexpr int kItems = 20000;
  std::atomic<int> notified{0};
  std::thread producer([&] {
    for (int i = 0; i < kItems; ++i) q.push(i);
    q.close();
  });
  long long sum = 0;
  int count = 0, last = -1;
  bool ordered = true;
  while (auto item = q.pop()) {
    ordered = ordered && *item == last + 1;
    last = *item;
    sum += *item;
    ++count;
  }
  producer.join();
  EXPECT_EQ(count, kItems);
  EXPECT_TRUE(ordered);
  EXPECT_EQ(sum, static_cast<long long>(kItems) * (kItems - 1) / 2);
  EXPECT_LE(q.stats().max_depth, 4u);
  EXPECT_EQ(q.stats().dropped, 0);
  (void)notified;
}

TEST(BoundedQueue, ManyProducersOneConsumerWithTheWakeCallback) {
  std::atomic<int> wakes{0};
  BoundedQueue<int> q(16, DropPolicy::kDropOldest, [&] { ++wakes; });
  std::vector<std::thread> producers;
  for (int p = 0; p < 4; ++p)
    producers.emplace_back([&] {
      for (int i = 0; i < 5000; ++i) q.push(i);
    });
  int64_t popped = 0;
  std::atomic<bool> done{false};
  std::thread consumer([&] {
    while (!done.load() || q.size() > 0) popped += static_cast<int64_t>(q.drain().size());
  });
  for (std::thread& t : producers) t.join();
  done = true;
  consumer.join();
  const QueueStats s = q.stats();
  EXPECT_EQ(s.pushed, 20000);
  EXPECT_EQ(wakes.load(), 20000);
  EXPECT_EQ(popped + s.dropped, 20000);  // every item either handed out or counted as dropped
  EXPECT_LE(s.max_depth, 16u);
}

TEST(BoundedQueue, RefusesZeroCapacity) {
  EXPECT_THROW(BoundedQueue<int>(0, DropPolicy::kDropOldest), std::invalid_argument);
}

}  // namespace
}  // namespace skystitch
