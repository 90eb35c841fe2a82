#pragma once
/// @file
/// Loop timing statistics without allocation in the tick.
///
/// Histogram: log-linear bins (as in HdrHistogram) with unit u: values below
/// 1024 u have bins of width u; above, each power of two is split into 512
/// bins, so a bin is at most 1/512 (0.2 %) of its value wide, up to 2^40 u.
/// Percentiles are read from the bins (upper bin edge, clipped to the exact
/// maximum), so they are exact to max(u, 0.2 %).
///
/// The 21504 bins (172 kB) are an anonymous mapping: with `prefault` (the
/// paced loop) every page is written at construction, so no Add faults a page
/// in; without it (the lockstep loop, which runs many short trials) only the
/// pages Add touches are ever materialised, and the scans (Percentile,
/// Buckets, copies) cover only the bins between the minimum and the maximum.
///
/// LoopStatistics collects, per tick:
///   period_ns   = t_i - t_{i-1} (tick start to tick start),
///   jitter_ns   = |period_ns - T|,
///   wake_late_ns = t_i - deadline_i (host clock only: how late the wake-up was),
///   compute_ns  = read return -> write return,
///   latency_ns  = round trip from writing command sequence s to reading a
///                 sample with echoed_sequence >= s (devices that echo).
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace hapticrig {

class Histogram {
 public:
  Histogram() = default;
  /// `unit_ns` > 0. Allocates here, never in Add; `prefault` writes every
  /// page of the bins now (see the file comment).
  explicit Histogram(std::int64_t unit_ns, bool prefault = true);
  Histogram(const Histogram& other);
  Histogram& operator=(const Histogram& other);
  Histogram(Histogram&&) noexcept = default;
  Histogram& operator=(Histogram&&) noexcept = default;
  ~Histogram() = default;

  void Add(std::int64_t value_ns) noexcept;  ///< negative values count in bin 0
  std::uint64_t count() const noexcept { return count_; }
  std::int64_t max_ns() const noexcept { return max_; }
  std::int64_t min_ns() const noexcept { return min_; }
  double mean_ns() const noexcept { return count_ ? sum_ / static_cast<double>(count_) : 0.0; }
  /// Value below which a fraction q in [0, 1] of the samples lie [ns].
  std::int64_t Percentile(double q) const noexcept;
  /// Counts in [edges_ns[i], edges_ns[i+1]), plus one final bucket >= the last edge.
  std::vector<std::uint64_t> Buckets(const std::vector<std::int64_t>& edges_ns) const;
  /// {count, min_us, mean_us, p50_us, p99_us, p999_us, max_us, unit_us}.
  nlohmann::json ToJson() const;

 private:
  static constexpr int kSub = 512;  // bins per power of two above 2 kSub units
  static constexpr int kMaxExp = 40;
  static constexpr std::size_t kBins = 2 * kSub + kSub * kMaxExp;
  struct Unmap {
    void operator()(std::uint64_t* bins) const noexcept;
  };
  static std::unique_ptr<std::uint64_t[], Unmap> MapBins(bool prefault);
  std::size_t Index(std::int64_t units) const noexcept;
  std::int64_t LowerUnits(std::size_t index) const noexcept;
  /// Bins [first, last] that can be non-zero (empty range when count_ == 0).
  std::size_t FirstUsed() const noexcept { return Index(min_ / unit_ns_); }
  std::size_t LastUsed() const noexcept { return Index(max_ / unit_ns_); }
  std::int64_t unit_ns_ = 1;
  std::unique_ptr<std::uint64_t[], Unmap> bins_;  // kBins counters, or null
  std::uint64_t count_ = 0;
  std::int64_t max_ = 0;
  std::int64_t min_ = 0;
  double sum_ = 0.0;
};

class LoopStatistics {
 public:
  /// Allocates the histograms for nominal period `period_ns`. `paced` false
  /// (a lockstep run, which has no period, wake-up or echo timing) allocates
  /// only the compute histogram, not prefaulted: the other Adds are no-ops
  /// and those histograms report no samples. `timed` false (a lockstep run in
  /// virtual time, LoopOptions::lockstep_timing) allocates none at all.
  explicit LoopStatistics(std::int64_t period_ns, bool paced = true, bool timed = true);

  void AddPeriod(std::int64_t period_ns) noexcept;
  void AddWakeLate(std::int64_t late_ns) noexcept { wake_late_.Add(late_ns); }
  void AddCompute(std::int64_t compute_ns) noexcept { compute_.Add(compute_ns); }
  void AddLatency(std::int64_t latency_ns) noexcept { latency_.Add(latency_ns); }

  const Histogram& period() const noexcept { return period_; }
  const Histogram& jitter() const noexcept { return jitter_; }
  const Histogram& wake_late() const noexcept { return wake_late_; }
  const Histogram& compute() const noexcept { return compute_; }
  const Histogram& latency() const noexcept { return latency_; }
  std::int64_t nominal_period_ns() const noexcept { return nominal_ns_; }

  /// Jitter histogram edges [µs]: 0 1 2 5 10 20 50 100 200 500 1000 and up.
  static std::vector<std::int64_t> JitterEdgesNs();
  /// {"period": {...}, "jitter": {...}, ..., "jitter_histogram": {edges_us, counts}}.
  nlohmann::json ToJson() const;
  /// Multi-line human report (the end-of-run printout).
  std::string Report() const;

 private:
  std::int64_t nominal_ns_;
  Histogram period_, jitter_, wake_late_, compute_, latency_;
};

}  // namespace hapticrig
