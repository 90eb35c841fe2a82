// Histogram percentiles are exact to the bin resolution (10 ns below 10.24 µs,
// 1/512 relative above), and the loop statistics turn periods into jitter.
#include "hapticrig/loop/loop_statistics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace hapticrig {
namespace {

TEST(Histogram, PercentilesOfAUniformSampleWithinOneBin) {
  // 0, 1, ..., 99999 ns: the q-quantile is 1e5 q within 0.2 %.
  Histogram h(10);
  for (int i = 0; i < 100000; ++i) h.Add(i);
  EXPECT_EQ(h.count(), 100000u);
  EXPECT_EQ(h.max_ns(), 99999);
  EXPECT_EQ(h.min_ns(), 0);
  EXPECT_NEAR(h.mean_ns(), 49999.5, 1e-6);
  for (double q : {0.5, 0.9, 0.99, 0.999}) {
    EXPECT_NEAR(static_cast<double>(h.Percentile(q)), 1e5 * q, 1e5 * q / 512 + 10) << q;
  }
  EXPECT_EQ(h.Percentile(1.0), 99999);
}

TEST(Histogram, SmallValuesAreExactToTheUnitAndOutliersToTheMax) {
  Histogram h(10);
  for (int i = 0; i < 999; ++i) h.Add(1000);
  h.Add(5'000'000'000);  // one 5 s stall
  EXPECT_EQ(h.Percentile(0.5), 1010);  // upper edge of the 10 ns bin [1000, 1010)
  EXPECT_EQ(h.Percentile(0.999), 1010);
  EXPECT_EQ(h.Percentile(1.0), 5'000'000'000);
  const auto b = h.Buckets({0, 1000, 2000});
  EXPECT_EQ(b[0], 0u);
  EXPECT_EQ(b[1], 999u);
  EXPECT_EQ(b[2], 1u);
}

TEST(Histogram, ACopyKeepsEveryCountAndALazyOneCountsTheSame) {
  // The bins of a non-prefaulted histogram read as zero until written, and a
  // copy (which copies only the bins between min and max) reports the same
  // percentiles and buckets as the original.
  Histogram eager(10), lazy(10, /*prefault=*/false);
  for (int i = 0; i < 5000; ++i) {
    const std::int64_t v = 200 + (i * 7919) % 30000;
    eager.Add(v);
    lazy.Add(v);
  }
  const Histogram copy = lazy;
  Histogram assigned;
  assigned = eager;
  const std::vector<std::int64_t> edges = {0, 1000, 10000, 20000};
  const std::vector<const Histogram*> others = {&lazy, &copy, &assigned};
  for (const Histogram* h : others) {
    EXPECT_EQ(h->count(), eager.count());
    EXPECT_EQ(h->min_ns(), eager.min_ns());
    EXPECT_EQ(h->max_ns(), eager.max_ns());
    for (double q : {0.0, 0.01, 0.5, 0.99, 1.0}) EXPECT_EQ(h->Percentile(q), eager.Percentile(q));
    EXPECT_EQ(h->Buckets(edges), eager.Buckets(edges));
  }
  const Histogram empty_copy = Histogram(10, false);
  EXPECT_EQ(empty_copy.count(), 0u);
  EXPECT_EQ(empty_copy.Percentile(0.5), 0);
  EXPECT_EQ(empty_copy.Buckets(edges), std::vector<std::uint64_t>(edges.size(), 0));
}

TEST(LoopStatistics, JitterIsTheDistanceOfThePeriodFromNominal) {
  LoopStatistics s(1'000'000);
  for (int i = 0; i < 1000; ++i) s.AddPeriod(i % 2 ? 1'000'000 + 3000 : 1'000'000 - 3000);
  EXPECT_NEAR(static_cast<double>(s.jitter().Percentile(0.5)), 3000.0, 30.0);
  EXPECT_NEAR(s.period().mean_ns(), 1e6, 1e-6);
  const nlohmann::json j = s.ToJson();
  EXPECT_EQ(j["jitter_histogram"]["counts"][2], 1000);  // all in [2, 5) µs
  EXPECT_NE(s.Report().find("jitter histogram: [0,1)us:0 [1,2)us:0 [2,5)us:1000"),
            std::string::npos)
      << s.Report();
}

}  // namespace
}  // namespace hapticrig
