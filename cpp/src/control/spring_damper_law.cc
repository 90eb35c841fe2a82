#include "hapticrig/control/spring_damper_law.h"

#include <cmath>
#include <limits>

#include "hapticrig/common/check.h"

namespace hapticrig {

void SpringDamperParameters::Validate() const {
  if (!std::isfinite(K_N_per_m)) ThrowInvalid("stiffness K must be finite, got ", K_N_per_m, " N/m");
  if (!std::isfinite(B_Ns_per_m)) {
    ThrowInvalid("damping B must be finite, got ", B_Ns_per_m, " Ns/m");
  }
  CheckPositive(T_s, "sample period T", "s");
  if (n < 0 || n > VelocityFilter::kMaxOrder) {
    ThrowInvalid("low-pass filter order n must be in [0, ", VelocityFilter::kMaxOrder, "], got ", n);
  }
  if (n > 0 && B_Ns_per_m != 0.0 && (!std::isfinite(f0_Hz) || !(f0_Hz > 0.0))) {
    ThrowInvalid("low-pass cut-off f0 must be positive and finite when n > 0, got ", f0_Hz,
                 " Hz (use n = 0 for an unfiltered velocity)");
  }
  if (k < 0 || k > 1000000) ThrowInvalid("software delay k must be in [0, 1000000] samples, got ", k);
}

namespace {
const SpringDamperParameters& Checked(const SpringDamperParameters& p) {
  p.Validate();
  return p;
}
}  // namespace

SpringDamperLaw::SpringDamperLaw(const SpringDamperParameters& params)
    : p_(Checked(params)),
      K_(params.K_N_per_m),
      B_(params.B_Ns_per_m),
      damped_(params.B_Ns_per_m != 0.0),
      filter_(params.T_s, params.f0_Hz, damped_ ? params.n : 0),
      delay_(params.k) {}

bool ValidSpringDamperGains(const SpringDamperGains& g) noexcept {
  if (!std::isfinite(g.K_N_per_m) || !std::isfinite(g.B_Ns_per_m)) return false;
  if (g.n < 0 || g.n > VelocityFilter::kMaxOrder) return false;
  if (g.n > 0 && g.B_Ns_per_m != 0.0 && !(std::isfinite(g.f0_Hz) && g.f0_Hz > 0.0)) return false;
  return true;
}

void SpringDamperLaw::Reset() noexcept {
  filter_.Reset();
  delay_.Reset();
  v_hat_ = 0.0;
  x_last_ = 0.0;
}

bool SpringDamperLaw::GetGains(SpringDamperGains* out) const noexcept {
  *out = SpringDamperGains{p_.K_N_per_m, p_.B_Ns_per_m, p_.f0_Hz, p_.n};
  return true;
}

bool SpringDamperLaw::SetGains(const SpringDamperGains& g) noexcept {
  if (!ValidSpringDamperGains(g)) return false;
  const bool damped = g.B_Ns_per_m != 0.0;
  if (damped && !damped_) filter_.Restart(x_last_);
  if (damped) filter_.Retune(g.f0_Hz, g.n);
  damped_ = damped;
  K_ = g.K_N_per_m;
  B_ = g.B_Ns_per_m;
  p_.K_N_per_m = g.K_N_per_m;
  p_.B_Ns_per_m = g.B_Ns_per_m;
  p_.f0_Hz = g.f0_Hz;
  p_.n = g.n;
  return true;
}

double SpringDamperLaw::velocity_estimate_m_s() const noexcept {
  return damped_ ? v_hat_ : std::numeric_limits<double>::quiet_NaN();
}

std::unique_ptr<LinearLaw> SpringDamperLaw::Clone() const {
  return std::make_unique<SpringDamperLaw>(*this);
}

}  // namespace hapticrig
