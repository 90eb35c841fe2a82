#pragma once
/// @file
/// An open-loop force pulse commanded by the loop before a control law takes
/// over: the impulse excitation of the Section VI experiments on a device
/// whose initial velocity cannot be set (real hardware).
///
/// A force impulse J [N s] is delivered as a rectangular pulse of
///   ticks   M = ceil(J / (F_max T))          (at least 1)
///   force   F_p = J / (M T)                  (|F_p| <= F_max)
/// over the first M samples (ZOH: each held for one period T), so that
/// sum F_p T = J exactly and the force limit F_max is respected. Through the
/// plant m x'' = F this gives the velocity step J / m of an impulse when
/// M T is short against the loop's oscillation period.
///
/// PulsedLaw runs its inner law on every sample (so the law's filters follow
/// the trajectory from t = 0) but, for the M samples from sample S =
/// start_tick on (S = 0 by default), returns F_p in place of the law's force;
/// outside them it returns the law's force.
///
/// ForcePulseRequest is what a caller asks for before the loop's period and
/// force limit are known: either a pulse (amplitude_N for duration_s) or an
/// impulse (impulse_Ns, delivered as above), starting at start_s. The loop
/// resolves it into a ForcePulse once the device is open.
#include <cstdint>
#include <string>

#include "hapticrig/control/control_law.h"

namespace hapticrig {

/// The rectangular pulse of a force impulse under a force limit.
struct ForcePulse {
  double force_N = 0.0;         ///< F_p [N]
  std::uint32_t ticks = 0;      ///< M samples (0: no pulse)
  double ticks_period_s = 0.0;  ///< M T [s]
  std::uint32_t start_tick = 0; ///< S: the first sample of the pulse
  double impulse_Ns() const noexcept { return force_N * ticks_period_s; }  ///< F_p M T [N s]
};

/// The pulse of impulse `impulse_Ns` [N s] (sign kept; 0 gives no pulse) at
/// sample period `period_s` [s] within |force| <= `max_force_N` [N]
/// (max_force_N = 0: no limit, one sample). Throws std::invalid_argument for
/// a non-finite impulse, a non-positive period or a negative limit.
ForcePulse PulseForImpulse(double impulse_Ns, double period_s, double max_force_N);

/// A force pulse as the user states it (units in the names).
///  - pulse:   amplitude_N [N] held for duration_s [s] (M = round(duration_s / T), >= 1);
///  - impulse: impulse_Ns [N s] != 0, amplitude and duration from PulseForImpulse
///             under the loop's force limit (amplitude_N and duration_s must be 0).
/// Both start at start_s [s] (S = round(start_s / T)).
struct ForcePulseRequest {
  double amplitude_N = 0.0;
  double duration_s = 0.0;
  double start_s = 0.0;
  double impulse_Ns = 0.0;
  /// Throws std::invalid_argument naming the bad field and the fix.
  void Validate() const;
  /// The pulse at sample period `period_s` [s] within |F| <= `max_force_N`
  /// [N] (0: no limit). Throws std::invalid_argument when a stated amplitude
  /// exceeds the limit (the safety saturation would clip it silently).
  ForcePulse Resolve(double period_s, double max_force_N) const;
  /// "impulse 0.01 N s from 0 s" / "pulse 2 N for 0.005 s from 0 s".
  std::string Describe() const;
};

class PulsedLaw final : public ControlLaw {
 public:
  /// `inner` must outlive this law.
  PulsedLaw(ControlLaw& inner, const ForcePulse& pulse) noexcept : inner_(inner), pulse_(pulse) {}
  double Update(double x_hat_m) noexcept override {
    const double law = inner_.Update(x_hat_m);
    const std::uint64_t i = sample_++;
    return (i >= pulse_.start_tick && i - pulse_.start_tick < pulse_.ticks) ? pulse_.force_N : law;
  }
  void Reset() noexcept override {
    inner_.Reset();
    sample_ = 0;
  }
  double velocity_estimate_m_s() const noexcept override {
    return inner_.velocity_estimate_m_s();
  }
  bool GetGains(SpringDamperGains* out) const noexcept override { return inner_.GetGains(out); }
  bool SetGains(const SpringDamperGains& g) noexcept override { return inner_.SetGains(g); }
  const ForcePulse& pulse() const noexcept { return pulse_; }

 private:
  ControlLaw& inner_;
  ForcePulse pulse_;
  std::uint64_t sample_ = 0;
};

}  // namespace hapticrig
