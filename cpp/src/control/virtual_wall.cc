#include "hapticrig/control/virtual_wall.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "hapticrig/common/check.h"

namespace hapticrig {

void VirtualWallParameters::Validate() const {
  contact.Validate();
  if (!std::isfinite(wall_position_m)) {
    ThrowInvalid("wall position must be finite, got ", wall_position_m, " m");
  }
  if (direction != 1 && direction != -1) {
    ThrowInvalid("wall direction must be +1 (wall at x > x_w) or -1 (x < x_w), got ", direction);
  }
}

namespace {
const VirtualWallParameters& Checked(const VirtualWallParameters& p) {
  p.Validate();
  return p;
}
}  // namespace

VirtualWall::VirtualWall(const VirtualWallParameters& params)
    : p_(Checked(params)),
      s_(params.direction),
      damped_(params.contact.B_Ns_per_m != 0.0),
      filter_(params.contact.T_s, params.contact.f0_Hz, damped_ ? params.contact.n : 0),
      delay_(params.contact.k) {}

double VirtualWall::Update(double x_hat_m) noexcept {
  x_last_ = x_hat_m;
  if (damped_) v_hat_ = filter_.Update(x_hat_m);
  const double p = s_ * (x_hat_m - p_.wall_position_m);
  double u = 0.0;
  if (p > 0.0) {
    u = p_.contact.K_N_per_m * p + (damped_ ? p_.contact.B_Ns_per_m * s_ * v_hat_ : 0.0);
    u = std::max(u, 0.0);
  }
  return -s_ * delay_.Push(u);
}

void VirtualWall::Reset() noexcept {
  filter_.Reset();
  delay_.Reset();
  v_hat_ = 0.0;
  x_last_ = 0.0;
}

bool VirtualWall::GetGains(SpringDamperGains* out) const noexcept {
  const SpringDamperParameters& c = p_.contact;
  *out = SpringDamperGains{c.K_N_per_m, c.B_Ns_per_m, c.f0_Hz, c.n};
  return true;
}

bool VirtualWall::SetGains(const SpringDamperGains& g) noexcept {
  if (!ValidSpringDamperGains(g)) return false;
  const bool damped = g.B_Ns_per_m != 0.0;
  if (damped && !damped_) filter_.Restart(x_last_);
  if (damped) filter_.Retune(g.f0_Hz, g.n);
  damped_ = damped;
  p_.contact.K_N_per_m = g.K_N_per_m;
  p_.contact.B_Ns_per_m = g.B_Ns_per_m;
  p_.contact.f0_Hz = g.f0_Hz;
  p_.contact.n = g.n;
  return true;
}

double VirtualWall::velocity_estimate_m_s() const noexcept {
  return damped_ ? v_hat_ : std::numeric_limits<double>::quiet_NaN();
}

std::vector<double> VirtualWall::ImpulseResponse(std::size_t n) const {
  return SpringDamperLaw(p_.contact).ImpulseResponse(n);
}

}  // namespace hapticrig
