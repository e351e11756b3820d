// A bounded queue between threads (a receiver pushes frames, the pipeline pops them), with a drop
// policy for when it is full and depth statistics. close() ends it: every waiting pop or push
// returns, pops hand out what is left and then nothing, pushes are refused. Thread-safe.
#pragma once

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <vector>

namespace skystitch {

enum class DropPolicy {
  kDropOldest,  // a push into a full queue drops its oldest item (live video: the newest frame matters)
  kDropNewest,  // ... refuses the new item
  kBlock,       // ... waits for room (or close())
};

enum class PushResult {
  kQueued,         // taken, nothing dropped
  kQueuedDropped,  // taken, the oldest item dropped to make room
  kRefused,        // not taken: full (kDropNewest) or closed
};

struct QueueStats {
  size_t capacity = 0;
  size_t depth = 0;      // items waiting now
  size_t max_depth = 0;  // the most that ever waited
  int64_t pushed = 0;    // items taken
  int64_t popped = 0;
  int64_t dropped = 0;   // items lost to the drop policy (oldest dropped, or new refused while open)
};

template <class T>
class BoundedQueue {
 public:
  // `on_push`, when given, runs after each accepted push, outside the lock (to wake a consumer that
  // waits on several queues).
  BoundedQueue(size_t capacity, DropPolicy policy, std::function<void()> on_push = {})
      : capacity_(capacity), policy_(policy), on_push_(std::move(on_push)) {
    if (capacity == 0) throw std::invalid_argument("BoundedQueue: capacity must be at least 1");
    stats_.capacity = capacity;
  }
  BoundedQueue(const BoundedQueue&) = delete;
  BoundedQueue& operator=(const BoundedQueue&) = delete;

  PushResult push(T item) {
    PushResult result = PushResult::kQueued;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      if (policy_ == DropPolicy::kBlock)
        room_.wait(lock, [&] { return closed_ || items_.size() < capacity_; });
      if (closed_) return PushResult::kRefused;
      if (items_.size() >= capacity_) {
        ++stats_.dropped;
        if (policy_ == DropPolicy::kDropNewest) return PushResult::kRefused;
        items_.pop_front();
        result = PushResult::kQueuedDropped;
      }
      items_.push_back(std::move(item));
      ++stats_.pushed;
      stats_.max_depth = std::max(stats_.max_depth, items_.size());
    }
    ready_.notify_one();
    if (on_push_) on_push_();
    return result;
  }

  // Waits for an item; nothing once the queue is closed and empty.
  std::optional<T> pop() {
    std::unique_lock<std::mutex> lock(mutex_);
    ready_.wait(lock, [&] { return closed_ || !items_.empty(); });
    return take(lock);
  }
  // Waits at most `timeout` (a poll interval, not a deadline the logic depends on).
  template <class Rep, class Period>
  std::optional<T> pop_for(std::chrono::duration<Rep, Period> timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    ready_.wait_for(lock, timeout, [&] { return closed_ || !items_.empty(); });
    return take(lock);
  }
  std::optional<T> try_pop() {
    std::unique_lock<std::mutex> lock(mutex_);
    return take(lock);
  }
  // Every item waiting now, oldest first, without waiting.
  std::vector<T> drain() {
    std::vector<T> out;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      out.reserve(items_.size());
      for (T& item : items_) out.push_back(std::move(item));
      stats_.popped += static_cast<int64_t>(items_.size());
      items_.clear();
    }
    room_.notify_all();
    return out;
  }

  void close() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closed_ = true;
    }
    ready_.notify_all();
    room_.notify_all();
  }
  bool closed() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return closed_;
  }
  size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return items_.size();
  }
  QueueStats stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    QueueStats s = stats_;
    s.depth = items_.size();
    return s;
  }

 private:
  std::optional<T> take(std::unique_lock<std::mutex>& lock) {
    if (items_.empty()) return std::nullopt;
    std::optional<T> item(std::move(items_.front()));
    items_.pop_front();
    ++stats_.popped;
    lock.unlock();
    room_.notify_one();
    return item;
  }

  const size_t capacity_;
  const DropPolicy policy_;
  const std::function<void()> on_push_;
  mutable std::mutex mutex_;
  std::condition_variable ready_, room_;
  std::deque<T> items_;
  bool closed_ = false;
  QueueStats stats_;
};

}  // namespace skystitch
