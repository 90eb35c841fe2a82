// The impulse excitation of the experiments on hardware: an open-loop force
// pulse F_p = J / (M T), M = ceil(J / (F_max T)), then the law
// (cpp/include/hapticrig/loop/pulse_excitation.h).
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

}  // namespace
}  // namespace hapticrig
