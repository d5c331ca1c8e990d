#pragma once
// A bounded, thread-safe FIFO joining the back-end's handlers (seed 002 Sect. III: "the communication between the
// subsystems is realized via synchronized queues"). Producers either wait for room (push) or never wait
// (tryPush: the real-time front-end); close() wakes everybody: pops drain what is left and then return nothing,
// pushes after close fail.
#include <algorithm>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <mutex>
#include <optional>

#include "rgbdslam/core/error.h"

namespace rgbdslam {

template <class T>
class BoundedQueue {
 public:
  /// Throws Error for capacity < 1.
  explicit BoundedQueue(std::size_t capacity) : capacity_(capacity) {
    if (capacity < 1) fail("BoundedQueue: capacity must be >= 1 (got {})", capacity);
  }
  BoundedQueue(const BoundedQueue&) = delete;
  BoundedQueue& operator=(const BoundedQueue&) = delete;

  /// Waits while the queue is full; false (item dropped) when the queue is or gets closed.
  bool push(T item) {
    std::unique_lock lock(mutex_);
    not_full_.wait(lock, [&] { return closed_ || items_.size() < capacity_; });
    if (closed_) return false;
    enqueue(std::move(item));
    lock.unlock();
    not_empty_.notify_one();
    return true;
  }

  /// Never waits: false when the queue is full or closed (the item is left untouched in that case).
  bool tryPush(T& item) {
    std::unique_lock lock(mutex_);
    if (closed_ || items_.size() >= capacity_) return false;
    enqueue(std::move(item));
    lock.unlock();
    not_empty_.notify_one();
    return true;
  }

  /// Waits for an item; nothing once the queue is closed and drained.
  std::optional<T> pop() {
    std::unique_lock lock(mutex_);
    not_empty_.wait(lock, [&] { return closed_ || !items_.empty(); });
    return takeFront(lock);
  }

  /// Never waits: nothing when empty.
  std::optional<T> tryPop() {
    std::unique_lock lock(mutex_);
    return takeFront(lock);
  }

  /// No more pushes; pops return what is left, then nothing.
  void close() {
    {
      std::lock_guard lock(mutex_);
      closed_ = true;
    }
    not_full_.notify_all();
    not_empty_.notify_all();
  }

  std::size_t size() const {
    std::lock_guard lock(mutex_);
    return items_.size();
  }
  std::size_t capacity() const { return capacity_; }
  bool closed() const {
    std::lock_guard lock(mutex_);
    return closed_;
  }
  /// Longest the queue has been (right after a push), for the run report.
  std::size_t maxSize() const {
    std::lock_guard lock(mutex_);
    return max_size_;
  }
  /// Sum of the lengths right after each push, and the number of pushes (mean = sum / pushes).
  std::size_t pushes() const {
    std::lock_guard lock(mutex_);
    return pushes_;
  }
  double meanSizeAtPush() const {
    std::lock_guard lock(mutex_);
    return pushes_ ? double(size_sum_) / double(pushes_) : 0.0;
  }

 private:
  /// Pops the front item (nothing when empty) and wakes a waiting producer, after releasing `lock`.
  std::optional<T> takeFront(std::unique_lock<std::mutex>& lock) {
    if (items_.empty()) return std::nullopt;
    T item = std::move(items_.front());
    items_.pop_front();
    lock.unlock();
    not_full_.notify_one();
    return item;
  }

  void enqueue(T&& item) {
    items_.push_back(std::move(item));
    max_size_ = std::max(max_size_, items_.size());
    size_sum_ += items_.size();
    ++pushes_;
  }

  const std::size_t capacity_;
  mutable std::mutex mutex_;
  std::condition_variable not_full_, not_empty_;
  std::deque<T> items_;
  bool closed_ = false;
  std::size_t max_size_ = 0, size_sum_ = 0, pushes_ = 0;
};

}  // namespace rgbdslam
