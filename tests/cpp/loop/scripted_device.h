#pragma once
// A small Device for the loop tests whose failures can be scripted: a point
// mass m x'' = F (semi-implicit Euler, one step of T per fresh read), position
// quantized to 1/counts_per_m, optionally paced by CLOCK_MONOTONIC (a report
// every T, Read blocks until the next one, like hidapi's blocking read), with
// scripted disconnection, skipped reports and timeouts. It echoes command
// sequences (1, 2, ... per accepted Write) one report later.
#include <time.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/loop/loop_core.h"

namespace hapticrig::testing {

struct ScriptedDeviceOptions {
  double mass_kg = 0.1;
  double period_s = 0.001;
  double counts_per_m = 20000.0;
  double max_force_N = 5.0;
  double x0_m = 0.0;
  double v0_m_s = 0.0;
  bool paced = false;                   // Read blocks until the next report time
  std::int64_t disconnect_after_reads = -1;  // kDisconnected from this read on
  std::int64_t skip_every = 0;          // every n-th report is skipped (sequence gap)
  std::int64_t timeouts_after_reads = -1;    // kTimeout from this read on
  std::int64_t bad_reports_at_read = -1;     // kProtocolError from this read on ...
  std::int64_t bad_reports = 0;              // ... for this many reads
};

class ScriptedDevice final : public Device {
 public:
  explicit ScriptedDevice(const ScriptedDeviceOptions& o) : o_(o), x_(o.x0_m), v_(o.v0_m_s) {}
  DeviceInfo Info() const override {
    DeviceInfo i;
    i.uri = "test://scripted";
    i.kind = "test";
    i.name = "scripted point mass";
    i.counts_per_m = o_.counts_per_m;
    i.delta_m = 1.0 / o_.counts_per_m;  // position_m = counts / counts_per_m
    i.max_force_N = o_.max_force_N;
    i.period_s = o_.period_s;
    return i;
  }
  std::vector<double> writes;  // every DoWrite, in order (reserved up front)
  std::int64_t reads() const { return reads_; }
  double force() const { return force_; }

 protected:
  void DoConfigure() override { writes.reserve(1 << 20); }
  IoStatus DoRead(DeviceSample* out) noexcept override {
    if (o_.disconnect_after_reads >= 0 && reads_ >= o_.disconnect_after_reads) {
      gone_ = true;
      return IoStatus::kDisconnected;
    }
    if (o_.timeouts_after_reads >= 0 && reads_ >= o_.timeouts_after_reads) {
      if (o_.paced) SleepNs(static_cast<std::int64_t>(o_.period_s * 1e9));
      return IoStatus::kTimeout;
    }
    if (o_.bad_reports_at_read >= 0 && reads_ >= o_.bad_reports_at_read &&
        bad_sent_ < o_.bad_reports) {
      ++bad_sent_;
      return IoStatus::kProtocolError;
    }
    const auto period_ns = static_cast<std::int64_t>(o_.period_s * 1e9);
    if (o_.paced) {
      if (next_ns_ == 0) next_ns_ = MonotonicNs();
      next_ns_ += period_ns;
      if (o_.skip_every > 0 && (seq_ + 1) % o_.skip_every == 0) {
        Step();
        ++seq_;  // this report was lost on the bus
        next_ns_ += period_ns;
      }
      SleepUntil(next_ns_);
    } else if (o_.skip_every > 0 && (seq_ + 1) % o_.skip_every == 0) {
      Step();
      ++seq_;
    }
    if (reads_ > 0) Step();
    ++reads_;
    ++seq_;
    const double counts = std::floor(x_ * o_.counts_per_m);
    out->encoder_counts = static_cast<std::int64_t>(counts);
    out->position_m = counts / o_.counts_per_m;
    out->device_time_us = static_cast<std::int64_t>(seq_ * o_.period_s * 1e6);
    out->sequence = static_cast<std::uint32_t>(seq_);
    out->echoed_sequence = commands_;
    out->status_flags = 0;
    return IoStatus::kOk;
  }
  IoStatus DoWrite(double f) noexcept override {
    if (gone_) return IoStatus::kDisconnected;
    force_ = f;
    if (writes.size() < writes.capacity()) writes.push_back(f);
    ++commands_;
    return IoStatus::kOk;
  }

 private:
  void Step() noexcept {
    v_ += o_.period_s * force_ / o_.mass_kg;
    x_ += o_.period_s * v_;
  }
  static void SleepUntil(std::int64_t t) noexcept {
    timespec ts{static_cast<time_t>(t / 1000000000), static_cast<long>(t % 1000000000)};
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
  }
  static void SleepNs(std::int64_t d) noexcept { SleepUntil(MonotonicNs() + d); }

  ScriptedDeviceOptions o_;
  double x_, v_;
  double force_ = 0.0;
  std::int64_t reads_ = 0;
  std::int64_t seq_ = 0;
  std::int64_t next_ns_ = 0;
  std::uint32_t commands_ = 0;
  bool gone_ = false;
  std::int64_t bad_sent_ = 0;
};

// A spring-damper on x̂ with a backward-difference velocity: F = -K x̂ - B v̂.
class TestSpringDamper final : public ControlLaw {
 public:
  TestSpringDamper(double K, double B, double T) : K_(K), B_(B), T_(T) {}
  double Update(double x) noexcept override {
    v_ = have_ ? (x - x_prev_) / T_ : 0.0;
    have_ = true;
    x_prev_ = x;
    return -K_ * x - B_ * v_;
  }
  void Reset() noexcept override { have_ = false; v_ = 0.0; }
  double velocity_estimate_m_s() const noexcept override { return v_; }

 private:
  double K_, B_, T_;
  bool have_ = false;
  double x_prev_ = 0.0, v_ = 0.0;
};

}  // namespace hapticrig::testing
