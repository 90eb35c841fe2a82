#pragma once
/// @file
/// A bounded, lock-free, single-producer / single-consumer ring buffer.
///
/// The producer (the real-time tick) calls TryPush; the consumer (the log
/// writer thread) calls TryPop / PopBulk. Neither side ever blocks or
/// allocates: storage is allocated once in the constructor. A push into a
/// full ring fails and is counted (dropped()), so the loop never waits on the
/// disk. Capacity is rounded up to a power of two.
///
/// Memory ordering: the producer writes the slot, then publishes head_ with
/// release; the consumer reads head_ with acquire before reading slots, and
/// publishes tail_ with release after it has copied them out.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "hapticrig/common/check.h"

namespace hapticrig {

template <typename T>
class SpscRing {
 public:
  /// `capacity` >= 2 elements (rounded up to a power of two).
  explicit SpscRing(std::size_t capacity) {
    if (capacity < 2 || capacity > (std::size_t{1} << 30)) {
      ThrowInvalid("ring capacity must be in [2, 2^30] elements, got ", capacity);
    }
    std::size_t n = 2;
    while (n < capacity) n <<= 1;
    slots_.resize(n);
    mask_ = n - 1;
  }

  std::size_t capacity() const noexcept { return mask_ + 1; }

  /// Producer only. False (and dropped() incremented) when full.
  bool TryPush(const T& value) noexcept {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    const std::size_t tail = tail_.load(std::memory_order_acquire);
    if (head - tail > mask_) {
      dropped_.store(dropped_.load(std::memory_order_relaxed) + 1, std::memory_order_relaxed);
      return false;
    }
    slots_[head & mask_] = value;
    head_.store(head + 1, std::memory_order_release);
    return true;
  }

  /// Consumer only. False when empty.
  bool TryPop(T* out) noexcept {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    const std::size_t head = head_.load(std::memory_order_acquire);
    if (tail == head) return false;
    *out = slots_[tail & mask_];
    tail_.store(tail + 1, std::memory_order_release);
    return true;
  }

  /// Consumer only. Copies up to `max` elements into `out`; returns how many.
  std::size_t PopBulk(T* out, std::size_t max) noexcept {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    const std::size_t head = head_.load(std::memory_order_acquire);
    std::size_t n = head - tail;
    if (n > max) n = max;
    for (std::size_t i = 0; i < n; ++i) out[i] = slots_[(tail + i) & mask_];
    tail_.store(tail + n, std::memory_order_release);
    return n;
  }

  /// Elements pushed and not yet popped (approximate while both sides run).
  std::size_t size() const noexcept {
    return head_.load(std::memory_order_acquire) - tail_.load(std::memory_order_acquire);
  }
  /// Pushes that failed because the ring was full.
  std::uint64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }

 private:
  std::vector<T> slots_;
  std::size_t mask_ = 0;
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
  alignas(64) std::atomic<std::uint64_t> dropped_{0};
};

}  // namespace hapticrig
