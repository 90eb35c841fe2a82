#include "hapticrig/loop/pulse_excitation.h"

#include <algorithm>
#include <cmath>

#include "hapticrig/common/check.h"

namespace hapticrig {

ForcePulse PulseForImpulse(double impulse_Ns, double period_s, double max_force_N) {
  if (!std::isfinite(impulse_Ns)) {
    ThrowInvalid("impulse must be finite, got ", impulse_Ns, " N s");
  }
  CheckPositive(period_s, "pulse sample period", "s");
  if (!(max_force_N >= 0.0) || !std::isfinite(max_force_N)) {
    ThrowInvalid("pulse force limit must be >= 0 (0: none) and finite, got ", max_force_N,
                 " N");
  }
  ForcePulse p;
  if (impulse_Ns == 0.0) return p;
  double ticks = 1.0;
  if (max_force_N > 0.0) {
    // A small relative slack so an impulse of exactly F_max T needs one sample.
    ticks = std::max(1.0, std::ceil(std::fabs(impulse_Ns) / (max_force_N * period_s) *
                                    (1.0 - 1e-12)));
  }
  if (ticks > 1e6) {
    ThrowInvalid("an impulse of ", impulse_Ns, " N s needs ", ticks, " samples at the force limit ",
                 max_force_N, " N; lower the impulse or raise the limit");
  }
  p.ticks = static_cast<std::uint32_t>(ticks);
  p.ticks_period_s = ticks * period_s;
  p.force_N = impulse_Ns / p.ticks_period_s;
  return p;
}

}  // namespace hapticrig
