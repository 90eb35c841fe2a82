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
};

}  // namespace hapticrig
