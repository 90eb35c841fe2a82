#pragma once
/// @file
/// The paper's virtual spring and damper, Eq. (15):
///
///   Q(z) = [K + B H(z)^n D(z)] z^-k,     F_a,i = -(q * x̂)_i
///
/// with D, H of Eqs. (2)-(3) (see VelocityFilter) and an optional software
/// delay of k samples. Inputs: x̂_i [m]. Output: F_a,i [N]. B = 0 skips the
/// velocity filter entirely (velocity_estimate_m_s() is then NaN).
#include "hapticrig/control/linear_law.h"

namespace hapticrig {

struct SpringDamperParameters {
  double K_N_per_m = 0.0;    ///< virtual stiffness K [N/m], finite
  double B_Ns_per_m = 0.0;   ///< virtual damping B [N s/m], finite
  double f0_Hz = 0.0;        ///< low-pass cut-off f0 = ω0/2π [Hz], > 0 when n > 0 and B != 0
  int n = 0;                 ///< number of first-order low-pass filters, in [0, 16]
  int k = 0;                 ///< software delay [samples], >= 0
  double T_s = 0.001;        ///< sample period T [s], > 0

  /// Throws std::invalid_argument naming the bad value.
  void Validate() const;
};

/// The rule SpringDamperParameters::Validate applies to K, B, f0, n, as a
/// noexcept test (what SetGains accepts).
bool ValidSpringDamperGains(const SpringDamperGains& g) noexcept;

class SpringDamperLaw final : public LinearLaw {
 public:
  explicit SpringDamperLaw(const SpringDamperParameters& params);

  double Update(double x_hat_m) noexcept override {
    x_last_ = x_hat_m;
    double u = K_ * x_hat_m;
    if (damped_) {
      v_hat_ = filter_.Update(x_hat_m);
      u += B_ * v_hat_;
    }
    return 0.0 - delay_.Push(u);  // 0.0 - u, not -u: no -0 force at rest
  }
  void Reset() noexcept override;
  double velocity_estimate_m_s() const noexcept override;
  std::unique_ptr<LinearLaw> Clone() const override;
  bool GetGains(SpringDamperGains* out) const noexcept override;
  /// K and B take effect at the next sample; a new f0 or n retunes the
  /// velocity filter keeping its states (VelocityFilter::Retune); switching
  /// damping on starts the filter from the last position (no velocity spike).
  bool SetGains(const SpringDamperGains& gains) noexcept override;

  const SpringDamperParameters& parameters() const noexcept { return p_; }

 private:
  SpringDamperParameters p_;
  double K_ = 0, B_ = 0;
  bool damped_ = false;
  VelocityFilter filter_;
  DelayLine delay_;
  double v_hat_ = 0;
  double x_last_ = 0;
};

}  // namespace hapticrig
