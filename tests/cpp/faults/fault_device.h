#pragma once
// A Device that forwards to the simulated device (the sim transport) and
// injects one scripted fault on the device path at read number `at_read`:
// the plant underneath keeps running, only what the loop sees is corrupted.
// Every Write (including the loop's final SafeStop) is recorded with the
// number of reads done before it, so a test can tell in which tick the force
// went to zero. Optionally paced: report i is due at t0 + i·T (Read sleeps
// until then), like a device clocked by its own 1 kHz reports.
#include <time.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/loop/loop_core.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig::testing {

enum class Fault {
  kNone,
  kStall,          // Read blocks `stall_s`, then returns kTimeout (no report)
  kLate,           // report `at_read` arrives `stall_s` late; the ones due meanwhile burst
  kSequenceJump,   // sequence numbers jump forward by `amount` from at_read on
  kSequenceRepeat, // report at_read repeats the previous sequence number
  kSequenceBack,   // sequence numbers go back by `amount` from at_read on
  kEncoderJump,    // x̂ and the counts jump by `amount` [m] from at_read on
  kEncoderOverflow,// the counter wraps to INT32_MIN at at_read
  kNaN,            // x̂ is NaN at at_read
  kInfinity,       // x̂ is +inf at at_read
  kDisappear,      // kDisconnected from at_read on (reads and writes)
};

struct FaultOptions {
  Fault fault = Fault::kNone;
  std::int64_t at_read = 100;
  double amount = 0.0;
  double stall_s = 0.05;
  bool paced = false;
};

struct WriteEvent {
  std::int64_t reads_before;  // reads done when this write happened
  double force_N;
};

class FaultDevice final : public Device {
 public:
  FaultDevice(SimDevice& sim, const FaultOptions& o) : sim_(sim), o_(o) {}
  DeviceInfo Info() const override {
    DeviceInfo i = sim_.Info();
    i.uri = "fault+" + i.uri;
    return i;
  }
  std::vector<WriteEvent> writes;  // reserved in DoConfigure: no allocation in the tick
  std::int64_t reads() const { return reads_; }

 protected:
  void DoConfigure() override {
    writes.reserve(1 << 20);
    sim_.Configure();
  }
  void DoActivate() override { sim_.Activate(); }
  void DoDeactivate() override { sim_.Deactivate(); }
  IoStatus DoRead(DeviceSample* out) noexcept override {
    const std::int64_t i = reads_;
    const bool now = i == o_.at_read;
    const bool from = i >= o_.at_read;
    if (o_.fault == Fault::kDisappear && from) {
      gone_ = true;
      ++reads_;
      return IoStatus::kDisconnected;
    }
    if (o_.fault == Fault::kStall && now) {
      SleepUntil(MonotonicNs() + static_cast<std::int64_t>(o_.stall_s * 1e9));
      ++reads_;
      return IoStatus::kTimeout;
    }
    if (o_.paced) {
      const auto period_ns = static_cast<std::int64_t>(sim_.Info().period_s * 1e9);
      if (t0_ns_ == 0) t0_ns_ = MonotonicNs();
      std::int64_t due = t0_ns_ + reports_ * period_ns;
      if (o_.fault == Fault::kLate && reports_ == o_.at_read) {
        due += static_cast<std::int64_t>(o_.stall_s * 1e9);
      }
      SleepUntil(due);
    }
    const IoStatus st = sim_.Read(out);
    if (st != IoStatus::kOk) return st;
    ++reads_;
    ++reports_;
    const double cpm = sim_.Info().counts_per_m;
    switch (o_.fault) {
      case Fault::kSequenceJump:
        if (from) out->sequence += static_cast<std::uint32_t>(o_.amount);
        break;
      case Fault::kSequenceBack:
        if (from) out->sequence -= static_cast<std::uint32_t>(o_.amount);
        break;
      case Fault::kSequenceRepeat:
        if (now) out->sequence = last_sequence_;
        break;
      case Fault::kEncoderJump:
        if (from) {
          out->position_m += o_.amount;
          out->encoder_counts += static_cast<std::int64_t>(std::llround(o_.amount * cpm));
        }
        break;
      case Fault::kEncoderOverflow:
        if (now) {
          out->encoder_counts = std::numeric_limits<std::int32_t>::min();
          out->position_m = static_cast<double>(out->encoder_counts) / cpm;
        }
        break;
      case Fault::kNaN:
        if (now) out->position_m = std::numeric_limits<double>::quiet_NaN();
        break;
      case Fault::kInfinity:
        if (now) out->position_m = std::numeric_limits<double>::infinity();
        break;
      default:
        break;
    }
    last_sequence_ = out->sequence;
    return IoStatus::kOk;
  }
  IoStatus DoWrite(double force_N) noexcept override {
    if (writes.size() < writes.capacity()) writes.push_back({reads_, force_N});
    if (gone_) return IoStatus::kDisconnected;
    return sim_.Write(force_N);
  }

 private:
  static void SleepUntil(std::int64_t t) noexcept {
    timespec ts{static_cast<time_t>(t / 1000000000), static_cast<long>(t % 1000000000)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) != 0) {
    }
  }

  SimDevice& sim_;
  FaultOptions o_;
  std::int64_t reads_ = 0;
  std::int64_t reports_ = 0;
  std::int64_t t0_ns_ = 0;
  std::uint32_t last_sequence_ = 0;
  bool gone_ = false;
};

}  // namespace hapticrig::testing
