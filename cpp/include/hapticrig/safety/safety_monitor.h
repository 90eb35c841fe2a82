#pragma once
/// @file
/// The safety interlocks between the control law and the device, applied
/// once per tick in this order (a ForceFilter, see loop/loop_core.h):
///
/// 1. InstabilityDetector on the law's force F_i. The ticks are grouped in
///    windows of W = round(window_s / T) samples. For window k let
///      A_k = (max F - min F) / 2   (oscillation amplitude [N]; energy ∝ A_k²)
///      z_k = number of sign changes of F_i - mean_{k-1}(F)
///    The detector trips when, for `growing_windows` consecutive windows,
///      z_k >= 2,  A_k >= min_amplitude_N  and  A_k >= growth_ratio · A_{k-1},
///    and the amplitude grew by at least `min_total_growth` over that streak
///    (a growing oscillation, not a ramp or a constant limit cycle), or when
///    for `saturated_windows` consecutive windows the law asked for more than
///    the force limit in both directions (an oscillation the saturation hides).
///    Once tripped the output is zero force for good and tripped() is true.
/// 2. VelocityBrake: v̂_i = LPF_fc[(x̂_i - x̂_{i-1}) / Δt_i] (first order,
///    cut-off velocity_cutoff_Hz). While |v̂| > velocity_limit_m_s (released
///    below 80 % of it) the law's force is replaced by the braking force -B_brake v̂.
/// 3. Saturation: |F| <= max_force_N (0: no limit).
///
/// Before all three, the sample itself is checked: a non-finite x̂, or a step
/// |x̂_i - x̂_{i-1}| > max_plausible_speed_m_s · Δt_i (an encoder glitch or
/// counter overflow no hand can cause), latches a sample fault: zero force for
/// good, kFlagReadError, sample_fault() and tripped() true.
///
/// Δt_i is the time between the two samples, T when they are consecutive
/// reports. Reports skipped, drained as stale or lost between two ticks make
/// it longer: with n_i the device sequence difference (serial-number
/// arithmetic; 1 if it is not > 1) and d_i = t_i - t_{i-1} the difference of
/// the device's sample times,
///   Δt_i = n_i T                      if the device time did not advance,
///   Δt_i = max(T, min(n_i T, d_i))    otherwise,
/// so a sequence that jumps while the device clock does not gains nothing,
/// and a device that reports faster than the loop ticks (n_i > 1 every tick,
/// d_i = T) is still judged per loop period.
///
/// Inputs: the sample (x̂ [m]) and the law force [N]; output: the force to
/// write [N] and LogFlag bits. No allocation, no exception, no I/O.
#include <cstdint>

#include "hapticrig/loop/loop_core.h"

namespace hapticrig {

struct InstabilityOptions {
  bool enabled = true;
  double window_s = 0.1;            ///< window length [s]
  double growth_ratio = 1.02;       ///< A_k / A_{k-1} that counts as growth, > 1
  int growing_windows = 5;          ///< consecutive growing windows to trip, >= 1
  double min_total_growth = 1.25;   ///< A_k / A_{start of streak} needed to trip, >= 1
  double min_amplitude_N = 0.2;     ///< amplitudes below this never trip [N]
  int saturated_windows = 2;        ///< consecutive both-way-saturated windows to trip
};

struct SafetyOptions {
  double period_s = 0.001;                ///< sample period T [s]
  double max_force_N = 0.0;               ///< saturation [N]; 0 = none
  double velocity_limit_m_s = 1.0;        ///< brake above this speed [m/s]; 0 = no brake
  double brake_damping_Ns_per_m = 5.0;    ///< B_brake [N s/m]
  double velocity_cutoff_Hz = 30.0;       ///< cut-off of the brake's velocity estimate [Hz]
  double max_plausible_speed_m_s = 20.0;  ///< faster x̂ steps are sensor faults [m/s]; 0 = off
  InstabilityOptions instability;
  /// Throws std::invalid_argument naming the bad field.
  void Validate() const;
};

/// Force saturation at ±max_force_N (0: unlimited).
inline double Saturate(double force_N, double max_force_N, bool* saturated) noexcept {
  *saturated = false;
  if (max_force_N <= 0.0) return force_N;
  if (force_N > max_force_N) {
    *saturated = true;
    return max_force_N;
  }
  if (force_N < -max_force_N) {
    *saturated = true;
    return -max_force_N;
  }
  return force_N;
}

class InstabilityDetector {
 public:
  InstabilityDetector(const InstabilityOptions& options, double period_s, double max_force_N);
  /// One sample of the law force. True once tripped (stays true).
  bool Update(double law_force_N) noexcept;
  bool tripped() const noexcept { return tripped_; }
  /// Why it tripped ("" before): a static buffer, no allocation.
  const char* message() const noexcept { return message_; }
  void Reset() noexcept;

 private:
  void EndWindow() noexcept;
  InstabilityOptions options_;
  double max_force_N_;
  int window_samples_;
  int n_ = 0;
  double min_ = 0.0, max_ = 0.0, sum_ = 0.0;
  double ref_ = 0.0, prev_amplitude_ = 0.0, streak_start_amplitude_ = 0.0;
  int last_sign_ = 0, sign_changes_ = 0;
  bool both_saturated_low_ = false, both_saturated_high_ = false;
  int growing_ = 0, saturated_ = 0;
  bool tripped_ = false;
  char message_[256] = {0};
};

class SafetyMonitor final : public ForceFilter {
 public:
  explicit SafetyMonitor(const SafetyOptions& options);

  double Filter(const DeviceSample& sample, double law_force_N,
                std::uint32_t* flags) noexcept override;

  /// The instability detector tripped or the device sent an impossible sample.
  bool tripped() const noexcept { return sample_fault_ || detector_.tripped(); }
  /// True when the trip is a sample fault (non-finite or impossible x̂ step).
  bool sample_fault() const noexcept { return sample_fault_; }
  const char* trip_message() const noexcept {
    return sample_fault_ ? sample_message_ : detector_.message();
  }
  std::uint64_t saturated_ticks() const noexcept { return saturated_ticks_; }
  std::uint64_t brake_ticks() const noexcept { return brake_ticks_; }
  double velocity_estimate_m_s() const noexcept { return v_; }
  const SafetyOptions& options() const noexcept { return options_; }
  void Reset() noexcept;

 private:
  SafetyOptions options_;
  InstabilityDetector detector_;
  double alpha_;  // LPF coefficient e^{-2π fc T}
  bool have_x_ = false;
  double x_prev_ = 0.0, v_ = 0.0;
  std::uint32_t sequence_prev_ = 0;
  std::int64_t device_time_prev_us_ = 0;
  bool braking_ = false;
  bool sample_fault_ = false;
  char sample_message_[256] = {0};
  std::uint64_t saturated_ticks_ = 0, brake_ticks_ = 0;
};

}  // namespace hapticrig
