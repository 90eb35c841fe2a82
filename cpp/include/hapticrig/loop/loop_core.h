#pragma once
/// @file
/// One loop tick: read -> control law -> write. The lockstep simulator and
/// the real-time paced loop both call exactly this code.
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
};

class LoopCore {
 public:
  /// Both references must outlive the LoopCore.
  LoopCore(Device& device, ControlLaw& law) noexcept : device_(device), law_(law) {}

  /// Read, run the law on the newest sample, write. On a read timeout the law
  /// is not advanced and nothing is written (kTimeout returned). On any other
  /// read error the device is sent zero force and the error is returned.
  IoStatus Tick(TickRecord* out) noexcept;

  std::uint64_t ticks() const noexcept { return tick_; }

 private:
  Device& device_;
  ControlLaw& law_;
  std::uint64_t tick_ = 0;
};

}  // namespace hapticrig
