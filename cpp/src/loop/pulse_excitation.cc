#include "hapticrig/loop/pulse_excitation.h"

#include <algorithm>
#include <cmath>
#include <sstream>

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

void ForcePulseRequest::Validate() const {
  if (!std::isfinite(amplitude_N)) {
    ThrowInvalid("force pulse amplitude_N must be finite, got ", amplitude_N, " N");
  }
  if (!(duration_s >= 0.0) || !std::isfinite(duration_s)) {
    ThrowInvalid("force pulse duration_s must be >= 0 and finite, got ", duration_s, " s");
  }
  if (!(start_s >= 0.0) || !std::isfinite(start_s)) {
    ThrowInvalid("force pulse start_s must be >= 0 and finite, got ", start_s, " s");
  }
  if (!std::isfinite(impulse_Ns)) {
    ThrowInvalid("force pulse impulse_Ns must be finite, got ", impulse_Ns, " N s");
  }
  if (impulse_Ns != 0.0 && (amplitude_N != 0.0 || duration_s != 0.0)) {
    ThrowInvalid("a force pulse is either an impulse (impulse_Ns = ", impulse_Ns,
                 " N s) or an amplitude and a duration (", amplitude_N, " N for ", duration_s,
                 " s), not both; give one of them");
  }
  if (impulse_Ns == 0.0 && amplitude_N != 0.0 && duration_s == 0.0) {
    ThrowInvalid("force pulse of ", amplitude_N,
                 " N has duration_s = 0; give its duration in seconds (e.g. 0.005)");
  }
}

ForcePulse ForcePulseRequest::Resolve(double period_s, double max_force_N) const {
  Validate();
  CheckPositive(period_s, "pulse sample period", "s");
  ForcePulse p;
  if (impulse_Ns != 0.0) {
    p = PulseForImpulse(impulse_Ns, period_s, max_force_N);
  } else if (amplitude_N != 0.0) {
    if (max_force_N > 0.0 && std::fabs(amplitude_N) > max_force_N) {
      ThrowInvalid("force pulse amplitude ", amplitude_N, " N exceeds the force limit ",
                   max_force_N, " N; lower amplitude_N or give the impulse (impulse_Ns) so the "
                   "pulse is spread over more samples");
    }
    const double ticks = std::max(1.0, std::round(duration_s / period_s));
    if (ticks > 1e9) ThrowInvalid("force pulse duration_s = ", duration_s, " s is too long");
    p.ticks = static_cast<std::uint32_t>(ticks);
    p.ticks_period_s = ticks * period_s;
    p.force_N = amplitude_N;
  }
  const double start = std::round(start_s / period_s);
  if (start > 4e9) ThrowInvalid("force pulse start_s = ", start_s, " s is too late");
  p.start_tick = static_cast<std::uint32_t>(start);
  return p;
}

std::string ForcePulseRequest::Describe() const {
  std::ostringstream os;
  if (impulse_Ns != 0.0) {
    os << "impulse " << impulse_Ns << " N s";
  } else {
    os << "pulse " << amplitude_N << " N for " << duration_s << " s";
  }
  os << " from " << start_s << " s";
  return os.str();
}

}  // namespace hapticrig
