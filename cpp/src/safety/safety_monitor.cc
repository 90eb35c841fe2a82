#include "hapticrig/safety/safety_monitor.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "hapticrig/common/check.h"
#include "hapticrig/logging/log_record.h"

namespace hapticrig {

void SafetyOptions::Validate() const {
  CheckPositive(period_s, "safety period_s", "s");
  CheckNonNegative(max_force_N, "max_force_N", "N");
  CheckNonNegative(velocity_limit_m_s, "velocity_limit_m_s (0 disables the brake)", "m/s");
  CheckNonNegative(brake_damping_Ns_per_m, "brake_damping_Ns_per_m", "Ns/m");
  CheckPositive(velocity_cutoff_Hz, "velocity_cutoff_Hz", "Hz");
  CheckNonNegative(max_plausible_speed_m_s, "max_plausible_speed_m_s (0 disables)", "m/s");
  const InstabilityOptions& i = instability;
  CheckPositive(i.window_s, "instability window_s", "s");
  if (i.window_s < 4 * period_s) {
    ThrowInvalid("instability window_s must span at least 4 samples (", 4 * period_s,
                 " s), got ", i.window_s, " s");
  }
  if (!(i.growth_ratio > 1.0)) {
    ThrowInvalid("instability growth_ratio must be > 1, got ", i.growth_ratio);
  }
  if (i.growing_windows < 1) {
    ThrowInvalid("instability growing_windows must be >= 1, got ", i.growing_windows);
  }
  if (i.saturated_windows < 1) {
    ThrowInvalid("instability saturated_windows must be >= 1, got ", i.saturated_windows);
  }
  CheckNonNegative(i.min_amplitude_N, "instability min_amplitude_N", "N");
  if (!(i.min_total_growth >= 1.0)) {
    ThrowInvalid("instability min_total_growth must be >= 1, got ", i.min_total_growth);
  }
}

InstabilityDetector::InstabilityDetector(const InstabilityOptions& options, double period_s,
                                         double max_force_N)
    : options_(options),
      max_force_N_(max_force_N),
      window_samples_(static_cast<int>(std::lround(options.window_s / period_s))) {
  if (window_samples_ < 4) window_samples_ = 4;
}

void InstabilityDetector::Reset() noexcept {
  n_ = 0;
  min_ = max_ = sum_ = 0.0;
  ref_ = prev_amplitude_ = streak_start_amplitude_ = 0.0;
  last_sign_ = sign_changes_ = 0;
  both_saturated_low_ = both_saturated_high_ = false;
  growing_ = saturated_ = 0;
  tripped_ = false;
  message_[0] = '\0';
}

bool InstabilityDetector::Update(double f) noexcept {
  if (tripped_ || !options_.enabled) return tripped_;
  if (!std::isfinite(f)) {
    tripped_ = true;
    std::snprintf(message_, sizeof(message_),
                  "instability detector: the control law returned a non-finite force");
    return true;
  }
  if (n_ == 0) {
    min_ = max_ = f;
    sum_ = 0.0;
    sign_changes_ = 0;
    both_saturated_low_ = both_saturated_high_ = false;
  }
  min_ = f < min_ ? f : min_;
  max_ = f > max_ ? f : max_;
  sum_ += f;
  const double d = f - ref_;
  const int sign = d > 0.0 ? 1 : (d < 0.0 ? -1 : 0);
  if (sign != 0) {
    if (last_sign_ != 0 && sign != last_sign_) ++sign_changes_;
    last_sign_ = sign;
  }
  if (max_force_N_ > 0.0) {
    if (f >= max_force_N_) both_saturated_high_ = true;
    if (f <= -max_force_N_) both_saturated_low_ = true;
  }
  if (++n_ >= window_samples_) EndWindow();
  return tripped_;
}

void InstabilityDetector::EndWindow() noexcept {
  const double amplitude = 0.5 * (max_ - min_);
  const bool oscillating = sign_changes_ >= 2;
  const bool growing = oscillating && amplitude >= options_.min_amplitude_N &&
                       amplitude >= options_.growth_ratio * prev_amplitude_ &&
                       prev_amplitude_ > 0.0;
  if (growing) {
    if (growing_ == 0) streak_start_amplitude_ = prev_amplitude_;
    ++growing_;
  } else {
    growing_ = 0;
  }
  saturated_ = (both_saturated_high_ && both_saturated_low_) ? saturated_ + 1 : 0;
  const double window_ms = options_.window_s * 1e3;
  if (growing_ >= options_.growing_windows &&
      amplitude >= options_.min_total_growth * streak_start_amplitude_) {
    tripped_ = true;
    std::snprintf(message_, sizeof(message_),
                  "instability detector: force oscillation grew %.2fx over %d windows of %.0f ms "
                  "(amplitude %.3g N -> %.3g N, %d sign changes in the last window); force set "
                  "to zero",
                  amplitude / streak_start_amplitude_, growing_, window_ms,
                  streak_start_amplitude_, amplitude, sign_changes_);
  } else if (saturated_ >= options_.saturated_windows) {
    tripped_ = true;
    std::snprintf(message_, sizeof(message_),
                  "instability detector: the law asked for more than the %.3g N force limit in "
                  "both directions for %d windows of %.0f ms (amplitude %.3g N); force set to "
                  "zero",
                  max_force_N_, saturated_, window_ms, amplitude);
  }
  prev_amplitude_ = amplitude;
  ref_ = sum_ / static_cast<double>(n_);
  n_ = 0;
}

SafetyMonitor::SafetyMonitor(const SafetyOptions& options)
    : options_((options.Validate(), options)),
      detector_(options.instability, options.period_s, options.max_force_N),
      alpha_(std::exp(-2.0 * M_PI * options.velocity_cutoff_Hz * options.period_s)) {}

void SafetyMonitor::Reset() noexcept {
  detector_.Reset();
  have_x_ = false;
  x_prev_ = v_ = 0.0;
  sequence_prev_ = 0;
  device_time_prev_us_ = 0;
  braking_ = false;
  sample_fault_ = false;
  sample_message_[0] = '\0';
  saturated_ticks_ = brake_ticks_ = 0;
}

double SafetyMonitor::Filter(const DeviceSample& sample, double law_force_N,
                             std::uint32_t* flags) noexcept {
  const double x = sample.position_m;
  // Time since the previous sample (Δt_i in the header).
  const double T = options_.period_s;
  double dt_s = T;
  if (have_x_) {
    const auto d = static_cast<std::int32_t>(sample.sequence - sequence_prev_);
    if (d > 1) dt_s = T * d;
    if (sample.device_time_us > device_time_prev_us_) {
      const double device_dt_s = static_cast<double>(sample.device_time_us -
                                                     device_time_prev_us_) * 1e-6;
      dt_s = std::max(T, std::min(dt_s, device_dt_s));
    }
  }
  if (!sample_fault_) {
    const double max_step_m = options_.max_plausible_speed_m_s * dt_s;
    if (!std::isfinite(x)) {
      sample_fault_ = true;
      std::snprintf(sample_message_, sizeof(sample_message_),
                    "safety: the device reported a non-finite position (%g m, encoder %lld); "
                    "force set to zero", x, static_cast<long long>(sample.encoder_counts));
    } else if (have_x_ && max_step_m > 0.0 && std::fabs(x - x_prev_) > max_step_m) {
      sample_fault_ = true;
      const auto periods = static_cast<unsigned>(std::lround(dt_s / T));
      std::snprintf(sample_message_, sizeof(sample_message_),
                    "safety: the position jumped %.6g m in %.3g ms (%u period%s of %.3g ms; "
                    "%.4g m/s, above the plausible %.4g m/s): encoder fault or counter "
                    "overflow; force set to zero", x - x_prev_, dt_s * 1e3, periods,
                    periods == 1 ? "" : "s", T * 1e3, std::fabs(x - x_prev_) / dt_s,
                    options_.max_plausible_speed_m_s);
    }
  }
  if (sample_fault_) {
    *flags |= kFlagReadError;
    return 0.0;
  }
  if (have_x_) {
    const double raw = (x - x_prev_) / dt_s;
    v_ = alpha_ * v_ + (1.0 - alpha_) * raw;
  }
  have_x_ = true;
  x_prev_ = x;
  sequence_prev_ = sample.sequence;
  device_time_prev_us_ = sample.device_time_us;

  if (detector_.Update(law_force_N)) {
    *flags |= kFlagInstability;
    return 0.0;
  }
  double f = law_force_N;
  const double vmax = options_.velocity_limit_m_s;
  if (vmax > 0.0) {
    const double speed = std::fabs(v_);
    if (speed > vmax) braking_ = true;
    if (braking_ && speed < 0.8 * vmax) braking_ = false;
    if (braking_) {
      f = -options_.brake_damping_Ns_per_m * v_;
      *flags |= kFlagVelocityBrake;
      ++brake_ticks_;
    }
  }
  bool saturated = false;
  f = Saturate(f, options_.max_force_N, &saturated);
  if (saturated) {
    *flags |= kFlagSaturated;
    ++saturated_ticks_;
  }
  return f;
}

}  // namespace hapticrig
