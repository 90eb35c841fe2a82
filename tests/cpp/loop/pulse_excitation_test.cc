// The impulse excitation of every experiment trial, on every device: an
// open-loop force pulse F_p = J / (M T), M = ceil(J / (F_max T)), then the law
// (cpp/include/hapticrig/loop/pulse_excitation.h); and the request the loop
// resolves into it once the period and the force limit are known.
#include "hapticrig/loop/pulse_excitation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>

#include "hapticrig/control/spring_damper_law.h"

namespace hapticrig {
namespace {

TEST(PulseForImpulse, OneSampleWhenWithinTheLimitElseSpreadKeepingTheImpulse) {
  // 5 mN s at T = 1 ms: 5 N for one sample under an 8 N limit (or none) ...
  for (double limit : {0.0, 8.0, 5.0}) {
    const ForcePulse p = PulseForImpulse(5e-3, 1e-3, limit);
    EXPECT_EQ(p.ticks, 1u) << limit;
    EXPECT_DOUBLE_EQ(p.force_N, 5.0);
  }
  // ... three samples of 5/3 N under a 2 N limit, the impulse kept exactly.
  const ForcePulse p = PulseForImpulse(5e-3, 1e-3, 2.0);
  EXPECT_EQ(p.ticks, 3u);
  EXPECT_NEAR(p.force_N, 5.0 / 3.0, 1e-12);
  EXPECT_NEAR(p.impulse_Ns(), 5e-3, 1e-15);
  // Sign kept; no impulse, no pulse.
  EXPECT_DOUBLE_EQ(PulseForImpulse(-5e-3, 1e-3, 2.0).force_N, -5.0 / 3.0);
  EXPECT_EQ(PulseForImpulse(0.0, 1e-3, 2.0).ticks, 0u);
}

TEST(PulseForImpulse, BadInputNamesTheValue) {
  try {
    PulseForImpulse(1e-3, 1e-3, -1.0);
    FAIL() << "negative limit accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("force limit must be >= 0"), std::string::npos);
  }
  EXPECT_THROW(PulseForImpulse(1e-3, 0.0, 1.0), std::invalid_argument);
  EXPECT_THROW(PulseForImpulse(std::nan(""), 1e-3, 1.0), std::invalid_argument);
}

TEST(PulsedLaw, PulseFirstThenTheLawWhoseFiltersFollowedTheMotion) {
  SpringDamperParameters p;
  p.K_N_per_m = 100.0;
  p.B_Ns_per_m = 0.5;
  p.f0_Hz = 30.0;
  p.n = 1;
  p.T_s = 1e-3;
  SpringDamperLaw inner(p), reference(p);
  PulsedLaw law(inner, PulseForImpulse(3e-3, 1e-3, 1.0));  // 3 samples of 1 N
  const double x[] = {0.0, 1e-4, 3e-4, 6e-4, 1e-3, 1.4e-3};
  for (int i = 0; i < 6; ++i) {
    const double f = law.Update(x[i]);
    const double r = reference.Update(x[i]);
    if (i < 3) {
      EXPECT_DOUBLE_EQ(f, 1.0) << i;
    } else {
      EXPECT_DOUBLE_EQ(f, r) << i;  // the law ran on every sample
    }
  }
  law.Reset();
  EXPECT_DOUBLE_EQ(law.Update(0.0), 1.0);  // the pulse again after a reset
}

TEST(PulsedLaw, ADelayedPulseReplacesTheLawOnlyOverItsSamples) {
  // S = 2, M = 2: the law's force, then F_p on samples 2 and 3, then the law.
  SpringDamperParameters p;
  p.K_N_per_m = 100.0;
  p.T_s = 1e-3;
  SpringDamperLaw inner(p), reference(p);
  ForcePulse pulse = PulseForImpulse(4e-3, 1e-3, 2.0);  // 2 samples of 2 N
  pulse.start_tick = 2;
  PulsedLaw law(inner, pulse);
  for (int i = 0; i < 6; ++i) {
    const double x = 1e-3 * i;
    const double f = law.Update(x);
    const double r = reference.Update(x);
    EXPECT_DOUBLE_EQ(f, (i == 2 || i == 3) ? 2.0 : r) << i;
  }
}

TEST(ForcePulseRequest, AnImpulseIsSpreadUnderTheLimitAndAPulseKeepsItsAmplitude) {
  // The Section VI impulse: 20 mN s at 1 kHz under the rig's 8 N is 3 samples of
  // 6.67 N (the hid:// experiment test's pulse), starting at round(start_s / T).
  ForcePulseRequest impulse;
  impulse.impulse_Ns = 0.02;
  impulse.start_s = 0.0104;
  const ForcePulse a = impulse.Resolve(1e-3, 8.0);
  EXPECT_EQ(a.ticks, 3u);
  EXPECT_NEAR(a.force_N, 0.02 / 3e-3, 1e-12);
  EXPECT_EQ(a.start_tick, 10u);
  EXPECT_EQ(impulse.Describe(), "impulse 0.02 N s from 0.0104 s");
  // A stated pulse: 2 N for round(5.4 ms / 1 ms) = 5 samples, never reshaped.
  ForcePulseRequest stated;
  stated.amplitude_N = 2.0;
  stated.duration_s = 0.0054;
  const ForcePulse b = stated.Resolve(1e-3, 8.0);
  EXPECT_EQ(b.ticks, 5u);
  EXPECT_DOUBLE_EQ(b.force_N, 2.0);
  EXPECT_EQ(b.start_tick, 0u);
  EXPECT_EQ(ForcePulseRequest{}.Resolve(1e-3, 8.0).ticks, 0u);  // nothing asked: no pulse
}

TEST(ForcePulseRequest, BadRequestsNameTheValueAndTheFix) {
  const auto message = [](const ForcePulseRequest& r, double limit) {
    try {
      r.Resolve(1e-3, limit);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  ForcePulseRequest both;
  both.impulse_Ns = 0.01;
  both.amplitude_N = 1.0;
  both.duration_s = 0.001;
  EXPECT_NE(message(both, 0.0).find("either an impulse"), std::string::npos);
  ForcePulseRequest no_duration;
  no_duration.amplitude_N = 1.0;
  EXPECT_NE(message(no_duration, 0.0).find("give its duration in seconds"), std::string::npos);
  ForcePulseRequest too_strong;
  too_strong.amplitude_N = 9.0;
  too_strong.duration_s = 0.002;
  EXPECT_NE(message(too_strong, 8.0).find("exceeds the force limit 8 N"), std::string::npos);
  ForcePulseRequest early;
  early.impulse_Ns = 0.01;
  early.start_s = -1.0;
  EXPECT_NE(message(early, 0.0).find("start_s must be >= 0"), std::string::npos);
}

}  // namespace
}  // namespace hapticrig
