#pragma once
/// @file
/// A virtual environment: the map from sensed (quantized) position to
/// actuator force, run once per sample.
///
/// Sign convention: the paper writes F_a(z) = Q(z) X̂(z) with the loop closed
/// negatively (characteristic equation 1 + L(z), Eq. 22). A law here returns
/// the force the actuator applies to the mass, i.e. F_a,i = -(q * x̂)_i, so a
/// spring pushes back: Update(x) = -K x for a pure spring. ImpulseResponse()
/// of a law is q(k) of Q(z) (positive for a spring), as used by the analysis.
#include <limits>

namespace hapticrig {

/// The spring-damper gains of Eq. (15) a law renders (the quantities a gains
/// envelope bounds): K [N/m], B [N s/m], low-pass cut-off f0 [Hz], order n.
struct SpringDamperGains {
  double K_N_per_m = 0.0;
  double B_Ns_per_m = 0.0;
  double f0_Hz = 0.0;
  int n = 0;
};

class ControlLaw {
 public:
  virtual ~ControlLaw() = default;
  /// One sample: x̂_i [m] in, actuator force F_a,i [N] out. noexcept, no allocation.
  virtual double Update(double x_hat_m) noexcept = 0;
  /// Back to rest (all internal states zero).
  virtual void Reset() noexcept = 0;
  /// Velocity estimate [m/s] of the last Update, NaN if the law has none.
  virtual double velocity_estimate_m_s() const noexcept {
    return std::numeric_limits<double>::quiet_NaN();
  }
  /// The spring-damper gains the law renders now; false when it has none
  /// (an LTI law, a Python law). noexcept, no allocation.
  virtual bool GetGains(SpringDamperGains* /*out*/) const noexcept { return false; }
  /// Switches to `gains` between two samples (internal states carry over, see
  /// the law); false, and nothing changes, when the law has no such gains or
  /// they are invalid for it. noexcept, no allocation (the loop calls it in
  /// the tick, after GainGuard allowed the change).
  virtual bool SetGains(const SpringDamperGains& /*gains*/) noexcept { return false; }
};

}  // namespace hapticrig
