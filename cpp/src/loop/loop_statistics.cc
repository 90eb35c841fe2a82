#include "hapticrig/loop/loop_statistics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <new>

#include <sys/mman.h>

#include "hapticrig/common/check.h"

namespace hapticrig {

void Histogram::Unmap::operator()(std::uint64_t* bins) const noexcept {
  ::munmap(bins, kBins * sizeof(std::uint64_t));
}

// Anonymous pages read as zero until written: no memset of 172 kB per
// histogram (a lockstep trial of 2000 ticks touches one or two pages).
std::unique_ptr<std::uint64_t[], Histogram::Unmap> Histogram::MapBins(bool prefault) {
  void* p = ::mmap(nullptr, kBins * sizeof(std::uint64_t), PROT_READ | PROT_WRITE,
                   MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (p == MAP_FAILED) throw std::bad_alloc();
  if (prefault) std::memset(p, 0, kBins * sizeof(std::uint64_t));
  return std::unique_ptr<std::uint64_t[], Unmap>(static_cast<std::uint64_t*>(p));
}

Histogram::Histogram(std::int64_t unit_ns, bool prefault) : unit_ns_(unit_ns) {
  if (unit_ns <= 0) ThrowInvalid("histogram unit must be positive, got ", unit_ns, " ns");
  bins_ = MapBins(prefault);
}

Histogram::Histogram(const Histogram& other)
    : unit_ns_(other.unit_ns_),
      count_(other.count_),
      max_(other.max_),
      min_(other.min_),
      sum_(other.sum_) {
  if (!other.bins_) return;
  bins_ = MapBins(false);
  if (count_ == 0) return;
  const std::size_t lo = FirstUsed(), hi = LastUsed();
  std::memcpy(bins_.get() + lo, other.bins_.get() + lo, (hi - lo + 1) * sizeof(std::uint64_t));
}

Histogram& Histogram::operator=(const Histogram& other) {
  if (this != &other) *this = Histogram(other);
  return *this;
}

// Units u < 2 kSub map to bin u; above, u = m 2^e with m in [kSub, 2 kSub)
// maps to 2 kSub + kSub (e - 1) + (m - kSub).
std::size_t Histogram::Index(std::int64_t u) const noexcept {
  if (u < 2 * kSub) return static_cast<std::size_t>(u);
  int e = 0;
  while ((u >> e) >= 2 * kSub) ++e;
  if (e > kMaxExp) return kBins - 1;
  const std::int64_t m = u >> e;
  return static_cast<std::size_t>(2 * kSub + kSub * (e - 1) + (m - kSub));
}

std::int64_t Histogram::LowerUnits(std::size_t i) const noexcept {
  if (i < 2 * kSub) return static_cast<std::int64_t>(i);
  const std::size_t j = i - 2 * kSub;
  const int e = static_cast<int>(j / kSub) + 1;
  const std::int64_t m = static_cast<std::int64_t>(j % kSub) + kSub;
  return m << e;
}

void Histogram::Add(std::int64_t v) noexcept {
  if (!bins_) return;
  if (v < 0) v = 0;
  ++bins_[Index(v / unit_ns_)];
  if (count_ == 0 || v > max_) max_ = v;
  if (count_ == 0 || v < min_) min_ = v;
  ++count_;
  sum_ += static_cast<double>(v);
}

std::int64_t Histogram::Percentile(double q) const noexcept {
  if (count_ == 0) return 0;
  q = std::clamp(q, 0.0, 1.0);
  auto target = static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(count_)));
  if (target == 0) target = 1;
  std::uint64_t acc = 0;
  for (std::size_t i = FirstUsed(), last = LastUsed(); i <= last; ++i) {
    acc += bins_[i];
    if (acc >= target) {
      const std::int64_t upper =
          (i + 1 < kBins ? LowerUnits(i + 1) : LowerUnits(i) + 1) * unit_ns_;
      return std::min<std::int64_t>(std::max<std::int64_t>(upper, min_), max_);
    }
  }
  return max_;
}

std::vector<std::uint64_t> Histogram::Buckets(const std::vector<std::int64_t>& edges) const {
  std::vector<std::uint64_t> out(edges.size(), 0);
  if (count_ == 0) return out;
  for (std::size_t i = FirstUsed(), last = LastUsed(); i <= last; ++i) {
    if (bins_[i] == 0) continue;
    const std::int64_t lo = LowerUnits(i) * unit_ns_;
    std::size_t b = 0;
    while (b + 1 < edges.size() && lo >= edges[b + 1]) ++b;
    out[b] += bins_[i];
  }
  return out;
}

nlohmann::json Histogram::ToJson() const {
  auto us = [](std::int64_t ns) { return static_cast<double>(ns) * 1e-3; };
  return {{"count", count_},
          {"min_us", us(min_)},
          {"mean_us", mean_ns() * 1e-3},
          {"p50_us", us(Percentile(0.5))},
          {"p99_us", us(Percentile(0.99))},
          {"p999_us", us(Percentile(0.999))},
          {"max_us", us(max_)},
          {"unit_us", us(unit_ns_)}};
}

LoopStatistics::LoopStatistics(std::int64_t period_ns, bool paced, bool timed)
    : nominal_ns_(period_ns) {
  if (period_ns <= 0) ThrowInvalid("loop period must be positive, got ", period_ns, " ns");
  if (!timed && !paced) return;
  // 10 ns units: exact to 10 ns below 10.24 µs, to 0.2 % above.
  compute_ = Histogram(10, /*prefault=*/paced);
  if (!paced) return;
  period_ = Histogram(10);
  jitter_ = Histogram(10);
  wake_late_ = Histogram(10);
  latency_ = Histogram(10);
}

void LoopStatistics::AddPeriod(std::int64_t p) noexcept {
  period_.Add(p);
  jitter_.Add(p > nominal_ns_ ? p - nominal_ns_ : nominal_ns_ - p);
}

std::vector<std::int64_t> LoopStatistics::JitterEdgesNs() {
  return {0, 1000, 2000, 5000, 10000, 20000, 50000, 100000, 200000, 500000, 1000000};
}

nlohmann::json LoopStatistics::ToJson() const {
  nlohmann::json edges_us = nlohmann::json::array();
  for (std::int64_t e : JitterEdgesNs()) edges_us.push_back(e / 1000);
  return {{"nominal_period_us", static_cast<double>(nominal_ns_) * 1e-3},
          {"period", period_.ToJson()},
          {"jitter", jitter_.ToJson()},
          {"wake_late", wake_late_.ToJson()},
          {"compute", compute_.ToJson()},
          {"latency", latency_.ToJson()},
          {"jitter_histogram",
           {{"edges_us", edges_us}, {"counts", jitter_.Buckets(JitterEdgesNs())}}}};
}

std::string LoopStatistics::Report() const {
  std::string out;
  char line[256];
  auto row = [&](const char* name, const Histogram& h) {
    if (h.count() == 0) {
      std::snprintf(line, sizeof(line), "  %-10s (none)\n", name);
    } else {
      std::snprintf(line, sizeof(line),
                    "  %-10s p50 %9.2f  p99 %9.2f  p99.9 %9.2f  max %9.2f us  (n=%llu)\n", name,
                    h.Percentile(0.5) * 1e-3, h.Percentile(0.99) * 1e-3,
                    h.Percentile(0.999) * 1e-3, h.max_ns() * 1e-3,
                    static_cast<unsigned long long>(h.count()));
    }
    out += line;
  };
  std::snprintf(line, sizeof(line), "loop timing (nominal period %.1f us):\n",
                static_cast<double>(nominal_ns_) * 1e-3);
  out += line;
  row("period", period_);
  row("jitter", jitter_);
  row("wake late", wake_late_);
  row("compute", compute_);
  row("latency", latency_);
  if (jitter_.count() > 0) {
    const auto edges = JitterEdgesNs();
    const auto counts = jitter_.Buckets(edges);
    out += "  jitter histogram:";
    for (std::size_t i = 0; i < counts.size(); ++i) {
      if (i + 1 < edges.size()) {
        std::snprintf(line, sizeof(line), " [%lld,%lld)us:%llu", (long long)(edges[i] / 1000),
                      (long long)(edges[i + 1] / 1000), (unsigned long long)counts[i]);
      } else {
        std::snprintf(line, sizeof(line), " >=%lldus:%llu", (long long)(edges[i] / 1000),
                      (unsigned long long)counts[i]);
      }
      out += line;
    }
    out += "\n";
  }
  return out;
}

}  // namespace hapticrig
