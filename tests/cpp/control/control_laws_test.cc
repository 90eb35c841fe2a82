// The control laws' impulse responses q(k) (cpp/src/control/) against
// independent recursions, and the unilateral wall's contact logic.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "hapticrig/control/lti_law.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/control/virtual_wall.h"

namespace hapticrig {
namespace {

// Coefficients of K + B H(z)^n D(z) z^-k as a power series in z^-1, by
// convolving D = (1 - z^-1)/T with n copies of H = (1-a) Σ a^j z^-j.
std::vector<double> SpringDamperSeries(double K, double B, double f0, int n, int k, double T,
                                       std::size_t len) {
  const double a = std::exp(-2 * M_PI * f0 * T);
  std::vector<double> s(len, 0.0);
  s[0] = 1 / T;
  if (len > 1) s[1] = -1 / T;
  for (int f = 0; f < n; ++f) {
    std::vector<double> h(len), out(len, 0.0);
    for (std::size_t j = 0; j < len; ++j) h[j] = (1 - a) * std::pow(a, static_cast<double>(j));
    for (std::size_t i = 0; i < len; ++i)
      for (std::size_t j = 0; i + j < len; ++j) out[i + j] += s[i] * h[j];
    s = out;
  }
  std::vector<double> q(len, 0.0);
  for (std::size_t i = 0; i + k < len; ++i) q[i + k] = B * s[i] + (i == 0 ? K : 0.0);
  return q;
}

void ExpectClose(const std::vector<double>& got, const std::vector<double>& want, double rel) {
  ASSERT_EQ(got.size(), want.size());
  double scale = 0.0;
  for (double w : want) scale = std::max(scale, std::abs(w));
  for (std::size_t i = 0; i < got.size(); ++i) ASSERT_NEAR(got[i], want[i], rel * scale) << i;
}

TEST(SpringDamperLaw, ImpulseResponseIsQOfEq15) {
  for (int n : {0, 1, 2, 4}) {
    for (int k : {0, 3}) {
      SpringDamperParameters p;
      p.K_N_per_m = 500;
      p.B_Ns_per_m = 1.5;
      p.f0_Hz = 30;
      p.n = n;
      p.k = k;
      p.T_s = 1e-3;
      const auto q = SpringDamperLaw(p).ImpulseResponse(200);
      ExpectClose(q, SpringDamperSeries(500, 1.5, 30, n, k, 1e-3, 200), 1e-12);
    }
  }
}

TEST(SpringDamperLaw, SpringPushesBackAndReportsVelocityEstimate) {
  SpringDamperParameters p;
  p.K_N_per_m = 100;
  SpringDamperLaw spring(p);
  EXPECT_EQ(spring.Update(0.01), -1.0);  // F = -K x
  EXPECT_TRUE(std::isnan(spring.velocity_estimate_m_s()));  // B = 0: no filter is run
  p.B_Ns_per_m = 2;
  p.n = 0;
  SpringDamperLaw damper(p);
  damper.Update(0.0);
  EXPECT_DOUBLE_EQ(damper.Update(0.001), -(100 * 0.001 + 2 * 1.0));  // v̂ = Δx/T = 1 m/s
  EXPECT_DOUBLE_EQ(damper.velocity_estimate_m_s(), 1.0);
  damper.Reset();
  EXPECT_DOUBLE_EQ(damper.Update(0.0), 0.0);
}

TEST(SpringDamperLaw, BadParametersNameTheValue) {
  SpringDamperParameters p;
  p.B_Ns_per_m = 1;
  p.n = 2;
  p.f0_Hz = -5;
  try {
    SpringDamperLaw law(p);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "low-pass cut-off f0 must be positive and finite when n > 0, got -5 Hz "
                           "(use n = 0 for an unfiltered velocity)");
  }
  p.f0_Hz = 30;
  p.k = -1;
  EXPECT_THROW(SpringDamperLaw law(p), std::invalid_argument);
}

TEST(LtiLaw, TransferFunctionImpulseResponseMatchesRecursion) {
  // Q(z) = (b0 + b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2): q_i = b_i - a1 q_{i-1} - a2 q_{i-2}.
  const std::vector<double> b{300, -250, 40}, a{2.0, -1.2, 0.5};  // a0 = 2 is normalized
  const auto q = LtiLaw::FromTransferFunction(b, a).ImpulseResponse(100);
  std::vector<double> want(100, 0.0);
  for (int i = 0; i < 100; ++i) {
    double v = i < 3 ? b[i] / 2 : 0.0;
    if (i >= 1) v -= a[1] / 2 * want[i - 1];
    if (i >= 2) v -= a[2] / 2 * want[i - 2];
    want[i] = v;
  }
  ExpectClose(q, want, 1e-12);
}

TEST(LtiLaw, SecondOrderSectionsEqualTheirProductAndReproduceSpringDamper) {
  // K + B H D with n = 1: [K + B (1-a)/T] - [K a + B (1-a)/T] z^-1 over 1 - a z^-1.
  const double K = 400, B = 0.8, T = 1e-3, a = std::exp(-2 * M_PI * 50 * T);
  const auto sos = LtiLaw::FromSecondOrderSections(
      {{K + B * (1 - a) / T, -(K * a + B * (1 - a) / T), 0, 1, -a, 0}, {1, 0, 0, 1, 0, 0}});
  ExpectClose(sos.ImpulseResponse(300), SpringDamperSeries(K, B, 50, 1, 0, T, 300), 1e-12);
  try {
    LtiLaw::FromTransferFunction({1.0}, {0.0, 1.0});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "LTI section 0: leading denominator coefficient a0 must be non-zero "
                           "(the law must be causal), got 0");
  }
}

TEST(VirtualWall, PushesOnlyOnPenetrationAndNeverPulls) {
  VirtualWallParameters p;
  p.contact.K_N_per_m = 1000;
  p.contact.B_Ns_per_m = 1.0;
  p.contact.n = 0;
  p.wall_position_m = 0.01;
  VirtualWall wall(p);
  EXPECT_EQ(wall.Update(0.0), 0.0);   // free space
  EXPECT_EQ(wall.Update(0.005), 0.0);
  // 1 mm inside, entering at 6 m/s: F = -(K p + B v̂).
  EXPECT_NEAR(wall.Update(0.011), -(1000 * 0.001 + 1.0 * 6.0), 1e-12);
  // Leaving fast: spring + damping would pull; the wall gives zero instead.
  EXPECT_EQ(wall.Update(0.0101), 0.0);
  p.direction = -1;  // wall at x < x_w
  VirtualWall left(p);
  left.Update(0.01);
  EXPECT_GT(left.Update(0.0099), 0.0);
  ExpectClose(wall.ImpulseResponse(50), SpringDamperSeries(1000, 1.0, 0, 0, 0, 1e-3, 50), 1e-12);
}

}  // namespace
}  // namespace hapticrig
