#pragma once
/// @file
/// One loop tick: read -> control law -> [force filter] -> write. The
/// lockstep simulator and the real-time paced loop both call exactly this code.
///
/// The optional ForceFilter sits between the law and the device: the safety
/// interlocks (saturation, velocity brake, instability detector) are one.
#include <cstdint>

#include "hapticrig/control/control_law.h"
#include "hapticrig/device/device.h"

namespace hapticrig {

/// What one tick did; filled by LoopCore::Tick.
struct TickRecord {
  std::uint64_t tick = 0;           ///< tick index since start
  DeviceSample sample;              ///< what was read
  double force_command_N = 0.0;     ///< what was written
  double velocity_estimate_m_s = 0.0;
  IoStatus read_status = IoStatus::kOk;
  IoStatus write_status = IoStatus::kOk;
  double force_law_N = 0.0;         ///< what the law asked for (before the filter)
  std::uint32_t filter_flags = 0;   ///< LogFlag bits reported by the filter
  std::int64_t read_done_ns = 0;    ///< CLOCK_MONOTONIC when Read returned (if timestamps on)
  std::int64_t write_done_ns = 0;   ///< CLOCK_MONOTONIC when Write returned (if timestamps on)
};

/// Maps the law's force to the force written, once per tick. noexcept, no
/// allocation. `flags` receives LogFlag bits (logging/log_record.h).
class ForceFilter {
 public:
  virtual ~ForceFilter() = default;
  virtual double Filter(const DeviceSample& sample, double law_force_N,
                        std::uint32_t* flags) noexcept = 0;
};

/// CLOCK_MONOTONIC [ns]. noexcept, no allocation (vDSO).
std::int64_t MonotonicNs() noexcept;

class LoopCore {
 public:
  /// All references must outlive the LoopCore. `filter` may be null.
  LoopCore(Device& device, ControlLaw& law, ForceFilter* filter = nullptr) noexcept
      : device_(device), law_(law), filter_(filter) {}

  /// Read, run the law on the newest sample, filter, write. On a read timeout
  /// the law is not advanced and nothing is written (kTimeout returned). On
  /// any other read error the device is sent zero force and the error is
  /// returned.
  IoStatus Tick(TickRecord* out) noexcept;

  /// Stamp read_done_ns / write_done_ns in each TickRecord (off by default).
  void set_timestamps(bool on) noexcept { timestamps_ = on; }

  std::uint64_t ticks() const noexcept { return tick_; }

 private:
  Device& device_;
  ControlLaw& law_;
  ForceFilter* filter_ = nullptr;
  bool timestamps_ = false;
  std::uint64_t tick_ = 0;
};

}  // namespace hapticrig
