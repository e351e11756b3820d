// A fixed pool of worker threads and a parallel-for over it.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace skystitch {

class ThreadPool {
 public:
  // `threads` threads in all, 0 meaning one per hardware thread: threads - 1 workers, and the
  // thread that calls parallel_for works as the last one.
  explicit ThreadPool(size_t threads = 0);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  size_t size() const { return workers_.size() + 1; }

  // Runs fn(i) for i in [0, n) on the calling thread and the workers, and returns when all have
  // ended; indices are handed out one at a time (no task objects, no queue per index), so a loop
  // over thousands of small items costs little more than its items. The first exception thrown by
  // any fn is rethrown here after every index has run. Several threads may call it at once, and fn
  // may call it again (the caller then works on its own loop).
  void parallel_for(size_t n, const std::function<void(size_t)>& fn);

 private:
  struct Job {
    const std::function<void(size_t)>* fn = nullptr;
    size_t n = 0;
    std::atomic<size_t> next{0};
    size_t helpers = 0;  // workers inside run(); guarded by the pool's mutex
    std::mutex error_mutex;
    std::exception_ptr error;
  };
  void work();
  static void run(Job* job);

  std::vector<std::thread> workers_;
  std::deque<Job*> jobs_;  // with indices left to hand out
  std::mutex mutex_;
  std::condition_variable wake_;  // workers: a job arrived, or stopping
  std::condition_variable idle_;  // callers: a worker left a job
  bool stopping_ = false;
};

// pool->parallel_for(n, fn), or a plain loop on this thread when `pool` is null or n < 2.
void parallel_for(ThreadPool* pool, size_t n, const std::function<void(size_t)>& fn);

}  // namespace skystitch
