// Gains that change between two samples (ControlLaw::SetGains, used by the
// loop's GainGuard): the law renders the new K, B, f0, n from the next sample
// on, its filter states carry over (no force spike), and invalid gains are
// refused without changing anything.
#include <gtest/gtest.h>

#include <cmath>

#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/control/virtual_wall.h"

namespace hapticrig {
namespace {

SpringDamperParameters Params(double K, double B, double f0, int n) {
  SpringDamperParameters p;
  p.K_N_per_m = K;
  p.B_Ns_per_m = B;
  p.f0_Hz = f0;
  p.n = n;
  p.T_s = 0.001;
  return p;
}

double X(int i) { return 1e-3 * std::sin(0.01 * i) + 2e-4 * i * 1e-3; }

TEST(LawGains, SettingTheSameGainsChangesNoSample) {
  SpringDamperLaw a(Params(300.0, 0.5, 40.0, 2)), b(Params(300.0, 0.5, 40.0, 2));
  for (int i = 0; i < 2000; ++i) {
    if (i == 700) {
      ASSERT_TRUE(b.SetGains({300.0, 0.5, 40.0, 2}));
    }
    ASSERT_EQ(a.Update(X(i)), b.Update(X(i))) << "sample " << i;
  }
}

TEST(LawGains, AStiffnessStepActsFromTheNextSample) {
  // B = 0: F = -K x exactly, before the change with K = 100, after with 250.
  SpringDamperLaw law(Params(100.0, 0.0, 0.0, 0));
  for (int i = 0; i < 100; ++i) {
    if (i == 50) {
      ASSERT_TRUE(law.SetGains({250.0, 0.0, 0.0, 0}));
    }
    EXPECT_EQ(law.Update(X(i)), 0.0 - (i < 50 ? 100.0 : 250.0) * X(i));
  }
  SpringDamperGains g;
  ASSERT_TRUE(law.GetGains(&g));
  EXPECT_EQ(g.K_N_per_m, 250.0);
  EXPECT_EQ(law.parameters().K_N_per_m, 250.0);
}

TEST(LawGains, SwitchingDampingOnStartsTheFilterFromTheLastPosition) {
  // At rest at x = 2 mm the velocity is 0; a filter started from x_prev = 0
  // would see a 2 m/s step (2 mm in 1 ms) and push B x 2 m/s = 1 N.
  SpringDamperLaw law(Params(100.0, 0.0, 0.0, 1));
  for (int i = 0; i < 10; ++i) law.Update(0.002);
  ASSERT_TRUE(law.SetGains({100.0, 0.5, 50.0, 1}));
  EXPECT_EQ(law.Update(0.002), 0.0 - 100.0 * 0.002);
  EXPECT_EQ(law.velocity_estimate_m_s(), 0.0);
}

TEST(LawGains, ANewCutOffOrOrderKeepsTheVelocityEstimateContinuous) {
  // On a ramp x = v t the estimate settles at v; retuning f0 50 -> 200 Hz and
  // n 1 -> 3 keeps it there (the added stages start at the last stage's
  // output), where a fresh filter would restart from zero.
  const double v = 0.01;  // m/s
  SpringDamperLaw law(Params(0.0, 1.0, 50.0, 1));
  for (int i = 0; i < 500; ++i) law.Update(v * i * 1e-3);
  EXPECT_NEAR(law.velocity_estimate_m_s(), v, 1e-9);
  ASSERT_TRUE(law.SetGains({0.0, 1.0, 200.0, 3}));
  for (int i = 500; i < 510; ++i) {
    law.Update(v * i * 1e-3);
    EXPECT_NEAR(law.velocity_estimate_m_s(), v, 1e-9) << "sample " << i;
  }
}

TEST(LawGains, InvalidGainsAreRefusedAndNothingChanges) {
  SpringDamperLaw law(Params(100.0, 0.5, 50.0, 2));
  EXPECT_FALSE(law.SetGains({NAN, 0.5, 50.0, 2}));
  EXPECT_FALSE(law.SetGains({100.0, 0.5, 50.0, 17}));
  EXPECT_FALSE(law.SetGains({100.0, 0.5, 0.0, 2}));  // damped and filtered needs f0 > 0
  EXPECT_EQ(law.parameters().n, 2);
  EXPECT_EQ(law.parameters().f0_Hz, 50.0);
}

TEST(LawGains, TheWallChangesItsContactGains) {
  VirtualWallParameters p;
  p.contact = Params(400.0, 0.0, 0.0, 0);
  VirtualWall wall(p);
  EXPECT_EQ(wall.Update(0.001), -0.4);  // 1 mm into the wall
  ASSERT_TRUE(wall.SetGains({800.0, 0.0, 0.0, 0}));
  EXPECT_EQ(wall.Update(0.001), -0.8);
  SpringDamperGains g;
  ASSERT_TRUE(wall.GetGains(&g));
  EXPECT_EQ(g.K_N_per_m, 800.0);
}

}  // namespace
}  // namespace hapticrig
