// A fixed pool of worker threads and a parallel-for over it.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <functional>
#include <mutex>
#include <queue>
#include <thread>
#include <vector>

namespace skystitch {

class ThreadPool {
 public:
  // `threads` workers; 0 means one per hardware thread.
  explicit ThreadPool(size_t threads = 0);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  size_t size() const { return workers_.size(); }

  // Runs fn(i) for i in [0, n) on the workers and waits for all of them. The first exception thrown
  // by any fn is rethrown here after every task has ended.
  void parallel_for(size_t n, const std::function<void(size_t)>& fn);

 private:
  void work();

  std::vector<std::thread> workers_;
  std::queue<std::function<void()>> tasks_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stopping_ = false;
};

// pool->parallel_for(n, fn), or a plain loop on this thread when `pool` is null or n < 2.
void parallel_for(ThreadPool* pool, size_t n, const std::function<void(size_t)>& fn);

}  // namespace skystitch
