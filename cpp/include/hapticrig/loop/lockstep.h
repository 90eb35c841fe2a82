#pragma once
/// @file
/// Lockstep running: LoopCore::Tick (read -> law -> write) N times as fast as
/// possible, no pacing. On a simulated device this is exactly the sampled loop
/// of Fig. 2(a): tick i reads the sample at t_i = i T, the law's force is held
/// over [t_i + t_d, t_{i+1} + t_d).
///
/// Per tick i the record holds (preallocated; the loop neither allocates nor
/// throws):
///   t_s        device time of the sample [s]
///   x_m        true position x(t_i) [m]           (NaN unless a SimDevice)
///   v_m_s      true velocity x'(t_i) [m/s]        (NaN unless a SimDevice)
///   x_hat_m    measured position x̂_i [m]
///   counts     encoder counts
///   v_hat_m_s  the law's velocity estimate v̂_i [m/s] (NaN if it has none)
///   F_a_N      actuator command written at t_i [N] (after saturation on a SimDevice)
///   F_h_N      force of the human on the device at t_i [N] (NaN unless a SimDevice)
#include <cstdint>
#include <string>
#include <vector>

#include "hapticrig/control/control_law.h"
#include "hapticrig/device/device.h"
#include "hapticrig/loop/loop_core.h"

namespace hapticrig {

struct LockstepOptions {
  std::uint64_t num_ticks = 1000;  ///< ticks to run (samples recorded), >= 1
};

struct LockstepRecord {
  std::vector<double> t_s, x_m, v_m_s, x_hat_m, v_hat_m_s, F_a_N, F_h_N;
  std::vector<std::int64_t> counts;
  /// Sizes every array to n (outside the loop).
  void Resize(std::size_t n);
  std::size_t size() const noexcept { return t_s.size(); }
};

struct LockstepSummary {
  bool ok = false;                  ///< all ticks ran with status ok
  std::uint64_t ticks_run = 0;      ///< ticks recorded (the record is trimmed to this)
  IoStatus status = IoStatus::kOk;  ///< status of the last tick
  std::string message;              ///< why the run stopped early; empty when ok
  /// One line, e.g. "lockstep: 1000 ticks ok".
  std::string BriefReport() const;
};

/// Runs `law` on `device` for options.num_ticks ticks. The device must be
/// active (std::invalid_argument otherwise, naming its state). The run stops
/// at the first tick whose read or write is not ok (a non-finite force from
/// the law is refused by Device::Write, which sends zero force); the summary
/// then names the tick, time, status and the offending force value.
LockstepSummary RunLockstep(Device& device, ControlLaw& law, const LockstepOptions& options,
                            LockstepRecord* record);

}  // namespace hapticrig
