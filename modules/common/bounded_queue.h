#pragma once
// BoundedQueue<T>: the only way stages hand data to each other. Capacity is
// fixed; when full, Push either drops the oldest item (camera-fed queues: the
// latest frame wins) or blocks (map and planner queues: nothing is lost).
// After Shutdown, Push returns false and Pop drains what is left, then
// returns nullopt.

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <mutex>
#include <optional>

#include <glog/logging.h>

namespace touchdown {

enum class Overflow { kDropOldest, kBlock };

template <typename T>
class BoundedQueue {
 public:
  BoundedQueue(size_t capacity, Overflow overflow) : capacity_(capacity), overflow_(overflow) {
    CHECK_GT(capacity, 0u);
  }
  BoundedQueue(const BoundedQueue&) = delete;
  BoundedQueue& operator=(const BoundedQueue&) = delete;

  // Returns false (and drops `item`) once the queue is shut down.
  bool Push(T item) {
    std::unique_lock lock(mutex_);
    if (overflow_ == Overflow::kBlock) {
      not_full_.wait(lock, [&] { return shutdown_ || items_.size() < capacity_; });
    }
    if (shutdown_) return false;
    if (items_.size() >= capacity_) {  // kDropOldest
      items_.pop_front();
      ++dropped_;
    }
    items_.push_back(std::move(item));
    ++pushed_;
    lock.unlock();
    not_empty_.notify_one();
    return true;
  }

  // Blocks until an item is available; nullopt after Shutdown and drained.
  std::optional<T> Pop() {
    std::unique_lock lock(mutex_);
    not_empty_.wait(lock, [&] { return shutdown_ || !items_.empty(); });
    return PopLocked(lock);
  }

  // Non-blocking pop.
  std::optional<T> TryPop() {
    std::unique_lock lock(mutex_);
    return PopLocked(lock);
  }

  void Shutdown() {
    {
      std::lock_guard lock(mutex_);
      shutdown_ = true;
    }
    not_empty_.notify_all();
    not_full_.notify_all();
  }

  size_t size() const {
    std::lock_guard lock(mutex_);
    return items_.size();
  }
  size_t capacity() const { return capacity_; }
  // Items discarded by kDropOldest since construction.
  size_t dropped() const {
    std::lock_guard lock(mutex_);
    return dropped_;
  }
  size_t pushed() const {
    std::lock_guard lock(mutex_);
    return pushed_;
  }
  bool is_shutdown() const {
    std::lock_guard lock(mutex_);
    return shutdown_;
  }

 private:
  std::optional<T> PopLocked(std::unique_lock<std::mutex>& lock) {
    if (items_.empty()) return std::nullopt;
    std::optional<T> item(std::move(items_.front()));
    items_.pop_front();
    lock.unlock();
    not_full_.notify_one();
    return item;
  }

  const size_t capacity_;
  const Overflow overflow_;
  mutable std::mutex mutex_;
  std::condition_variable not_empty_;
  std::condition_variable not_full_;
  std::deque<T> items_;
  bool shutdown_ = false;
  size_t dropped_ = 0;
  size_t pushed_ = 0;
};

}  // namespace touchdown
