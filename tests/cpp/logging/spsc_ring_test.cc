// The SPSC ring hands every element from one producer thread to one consumer
// thread exactly once and in order, and counts (never blocks on) a full ring.
#include "hapticrig/logging/spsc_ring.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <stdexcept>
#include <thread>
#include <vector>

namespace hapticrig {
namespace {

TEST(SpscRing, CapacityRoundsUpToAPowerOfTwoAndRejectsTiny) {
  SpscRing<int> r(100);
  EXPECT_EQ(r.capacity(), 128u);
  try {
    SpscRing<int> bad(1);
    FAIL() << "capacity 1 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "ring capacity must be in [2, 2^30] elements, got 1");
  }
}

TEST(SpscRing, FullRingDropsAndCountsWithoutBlocking) {
  SpscRing<int> r(4);
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(r.TryPush(i));
  EXPECT_FALSE(r.TryPush(99));
  EXPECT_FALSE(r.TryPush(100));
  EXPECT_EQ(r.dropped(), 2u);
  int v = -1;
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(r.TryPop(&v));
    EXPECT_EQ(v, i);  // FIFO; the dropped values never appear
  }
  EXPECT_FALSE(r.TryPop(&v));
}

TEST(SpscRing, TwoThreadsTransferEveryElementInOrder) {
  constexpr std::uint64_t kN = 2'000'000;
  SpscRing<std::uint64_t> r(1024);
  std::thread producer([&] {
    for (std::uint64_t i = 0; i < kN; ++i) {
      while (!r.TryPush(i)) std::this_thread::yield();
    }
  });
  std::vector<std::uint64_t> buf(256);
  std::uint64_t expected = 0;
  bool in_order = true;
  while (expected < kN) {
    const std::size_t n = r.PopBulk(buf.data(), buf.size());
    for (std::size_t i = 0; i < n; ++i) in_order = in_order && (buf[i] == expected++);
    if (n == 0) std::this_thread::yield();
  }
  producer.join();
  EXPECT_TRUE(in_order);
  EXPECT_EQ(expected, kN);
  // The producer retried on full instead of dropping; each failed try counted.
  EXPECT_EQ(r.size(), 0u);
}

}  // namespace
}  // namespace hapticrig
