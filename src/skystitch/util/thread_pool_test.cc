#include "skystitch/util/thread_pool.h"

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <thread>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

namespace skystitch {
namespace {

TEST(ThreadPool, RunsEveryIndexExactlyOnce) {
  ThreadPool pool(3);
  std::vector<std::atomic<int>> hits(1000);
  pool.parallel_for(hits.size(), [&](size_t i) { hits[i]++; });
  for (const auto& h : hits) EXPECT_EQ(h.load(), 1);
}

TEST(ThreadPool, RethrowsTheFirstErrorAfterAllTasksEnd) {
  ThreadPool pool(2);
  std::atomic<int> ran{0};
  EXPECT_THROW(pool.parallel_for(50,
                                 [&](size_t i) {
                                   ran++;
                                   if (i == 7) throw std::runtime_error("boom");
                                 }),
               std::runtime_error);
  EXPECT_EQ(ran.load(), 50);
  // The pool stays usable.
  std::atomic<int> again{0};
  pool.parallel_for(10, [&](size_t) { again++; });
  EXPECT_EQ(again.load(), 10);
}

TEST(ThreadPool, UsesEveryThreadAndTheCallerIsOneOfThem) {
  ThreadPool pool(3);
  EXPECT_EQ(pool.size(), 3u);
  std::mutex m;
  std::set<std::thread::id> seen;
  std::atomic<int> inside{0}, most{0};
  pool.parallel_for(60, [&](size_t) {
    const int now = ++inside;
    int prev = most.load();
    while (now > prev && !most.compare_exchange_weak(prev, now)) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    --inside;
    std::lock_guard<std::mutex> lock(m);
    seen.insert(std::this_thread::get_id());
  });
  EXPECT_EQ(seen.size(), 3u);
  EXPECT_TRUE(seen.count(std::this_thread::get_id()));
  EXPECT_LE(most.load(), 3);  // never more at once than the pool's size
  ThreadPool one(1);
  EXPECT_EQ(one.size(), 1u);
  int sum = 0;
  one.parallel_for(10, [&](size_t i) { sum += static_cast<int>(i); });  // on this thread alone
  EXPECT_EQ(sum, 45);
}

TEST(ThreadPool, NestedAndConcurrentCallsFinish) {
  ThreadPool pool(2);
  std::atomic<int> total{0};
  // Two outside threads at once, each of whose items runs a loop of its own on the same pool.
  auto outer = [&] {
    pool.parallel_for(8, [&](size_t) { pool.parallel_for(16, [&](size_t) { total++; }); });
  };
  std::thread a(outer), b(outer);
  a.join();
  b.join();
  EXPECT_EQ(total.load(), 2 * 8 * 16);
}

}  // namespace
}  // namespace skystitch
