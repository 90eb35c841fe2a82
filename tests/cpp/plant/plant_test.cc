// Physics checks of the sampled nonlinear hybrid plant (cpp/src/plant/plant.cc).
#include "hapticrig/plant/plant.h"

#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>
#include <unsupported/Eigen/MatrixFunctions>

namespace hapticrig {
namespace {

double MaxAbs(const std::vector<double>& v) {
  double m = 0.0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

// The linear discrete model of Eqs. (10)-(12), built here from the ZOH
// equivalent of the continuous plant (matrix exponential of the augmented
// system) and an independent spring-damper recursion, run in closed loop.
struct DiscreteLoop {
  double K, B, f0, T;
  int n, k;
};

std::vector<double> LinearDiscreteModel(double M, double beta, double kh, const DiscreteLoop& law,
                                        double x0, double v0, int steps, double frac = 0.0) {
  auto zoh = [&](double h) {
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    a << 0, 1, 0, -kh / M, -beta / M, 1 / M, 0, 0, 0;
    return Eigen::Matrix3d((a * h).exp());
  };
  const Eigen::Matrix3d e_full = zoh(law.T), e1 = zoh(frac * law.T), e2 = zoh((1 - frac) * law.T);
  const double a = std::exp(-2 * M_PI * law.f0 * law.T);
  std::vector<double> y(law.n, 0.0), u;  // u_i = K x_i + B v̂_i before the delay
  double xprev = 0.0;
  Eigen::Vector3d z(x0, v0, 0.0);
  std::vector<double> xs;
  for (int i = 0; i < steps; ++i) {
    const double x = z(0);
    xs.push_back(x);
    double vhat = (x - xprev) / law.T;
    xprev = x;
    for (int j = 0; j < law.n; ++j) {
      y[j] = a * y[j] + (1 - a) * vhat;
      vhat = y[j];
    }
    u.push_back(law.K * x + law.B * vhat);
    const auto F = [&](int idx) { return idx >= 0 ? -u[idx] : 0.0; };
    if (frac == 0.0) {
      z(2) = F(i - law.k);
      z = e_full * z;
    } else {
      z(2) = F(i - law.k - 1);
      z = e1 * z;
      z(2) = F(i - law.k);
      z = e2 * z;
    }
  }
  return xs;
}

// Runs the plant in the same closed loop (the law written out explicitly so
// the plant test does not depend on the control layer).
std::vector<double> RunPlantLoop(Plant& plant, const DiscreteLoop& law, int steps) {
  const double a = std::exp(-2 * M_PI * law.f0 * law.T);
  std::vector<double> y(law.n, 0.0), u, xs;
  double xprev = 0.0;
  for (int i = 0; i < steps; ++i) {
    if (i > 0) plant.Advance();
    const double x = plant.measured_position_m();
    xs.push_back(plant.position_m());
    double vhat = (x - xprev) / law.T;
    xprev = x;
    for (int j = 0; j < law.n; ++j) {
      y[j] = a * y[j] + (1 - a) * vhat;
      vhat = y[j];
    }
    u.push_back(law.K * x + law.B * vhat);
    plant.SetCommand(i - law.k >= 0 ? -u[i - law.k] : 0.0);
  }
  return xs;
}

void ExpectRelativelyEqual(const std::vector<double>& a, const std::vector<double>& b,
                           double rel) {
  ASSERT_EQ(a.size(), b.size());
  const double scale = MaxAbs(b);
  ASSERT_GT(scale, 0.0);
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_NEAR(a[i], b[i], rel * scale) << "sample " << i;
  }
}

TEST(PlantExactness, FrictionlessUnquantizedEqualsLinearDiscreteModel) {
  // c = 0, Δ = 0, t_d = 5 T: the plant sampled at T is the ZOH-equivalent model
  // of Eq. (10) with the delay z^-5 of Eq. (11), to rounding.
  PlantParameters p;
  p.m_kg = 0.094;
  p.b_Ns_per_m = 0.1;
  p.T_s = 1e-3;
  p.td_s = 5e-3;
  p.v0_m_s = 0.2;
  Plant plant(p);
  // Software delay is zero here: the plant carries the 5 samples.
  const DiscreteLoop law{300.0, 0.5, 30.0, 1e-3, 2, 0};
  const auto got = RunPlantLoop(plant, law, 3000);
  DiscreteLoop delayed = law;
  delayed.k = 5;
  const auto want = LinearDiscreteModel(p.m_kg, p.b_Ns_per_m, 0.0, delayed, 0.0, 0.2, 3000);
  ExpectRelativelyEqual(got, want, 1e-12);
}

TEST(PlantExactness, CoupledHumanAndFractionalDelayEqualLinearDiscreteModel) {
  // Human m_h, b_h, k_h rigidly coupled (Eq. 9) and t_d = 2.5 T split inside the sample.
  PlantParameters p;
  p.m_kg = 0.25;
  p.b_Ns_per_m = 0.5;
  p.T_s = 1e-3;
  p.td_s = 2.5e-3;
  p.human.m_h_kg = 0.1;
  p.human.b_h_Ns_per_m = 2.0;
  p.human.k_h_N_per_m = 200.0;
  p.x0_m = 0.01;
  Plant plant(p);
  const DiscreteLoop law{500.0, 1.0, 50.0, 1e-3, 1, 0};
  const auto got = RunPlantLoop(plant, law, 2000);
  DiscreteLoop delayed = law;
  delayed.k = 2;
  const auto want = LinearDiscreteModel(0.35, 2.5, 200.0, delayed, 0.01, 0.0, 2000, 0.5);
  ExpectRelativelyEqual(got, want, 1e-12);
}

TEST(PlantFriction, StictionHoldsWithoutDriftFor1e5Samples) {
  // |F_a| <= c at rest: the mass does not move at all, not even by rounding.
  PlantParameters p;
  p.m_kg = 0.094;
  p.b_Ns_per_m = 0.1;
  p.c_N = 0.11;
  p.x0_m = 0.0123;
  Plant plant(p);
  for (int i = 0; i < 100000; ++i) {
    plant.SetCommand(i % 2 ? 0.11 : -0.1);  // alternating, always within c
    plant.Advance();
    ASSERT_EQ(plant.position_m(), 0.0123);
    ASSERT_EQ(plant.velocity_m_s(), 0.0);
  }
  EXPECT_TRUE(plant.stuck());
}

TEST(PlantFriction, StictionHoldsAgainstHandSpring) {
  // Hand spring k_h pulls with k_h |x - x_hand| = 0.08 N < c: stays put.
  PlantParameters p;
  p.m_kg = 0.094;
  p.b_Ns_per_m = 0.1;
  p.c_N = 0.11;
  p.human.k_h_N_per_m = 100.0;
  p.human.hand_position_m = 0.0008;
  Plant plant(p);
  for (int i = 0; i < 100000; ++i) plant.Advance();
  EXPECT_EQ(plant.position_m(), 0.0);
  EXPECT_EQ(plant.velocity_m_s(), 0.0);
}

TEST(PlantFriction, BreaksAwayWhenForceExceedsFriction) {
  // F = c + 0.01 N from rest: m v' = (F - c) - b v, so v(t) = (F - c)/b (1 - e^{-bt/m}).
  PlantParameters p;
  p.m_kg = 0.094;
  p.b_Ns_per_m = 0.1;
  p.c_N = 0.11;
  Plant plant(p);
  plant.SetCommand(0.12);
  for (int i = 0; i < 500; ++i) plant.Advance();
  const double t = plant.time_s();
  const double v = 0.01 / 0.1 * (1 - std::exp(-0.1 * t / 0.094));
  EXPECT_NEAR(plant.velocity_m_s(), v, 1e-14);
  EXPECT_GT(plant.position_m(), 0.0);
  // Stops exactly, at the analytic distance, once the force is removed.
  plant.SetCommand(0.0);
  const double v1 = plant.velocity_m_s(), x1 = plant.position_m();
  for (int i = 0; i < 2000; ++i) plant.Advance();
  EXPECT_TRUE(plant.stuck());
  // m v' = -c - b v: distance (m/b) (v1 - (c/b) ln(1 + b v1/c)).
  const double d = 0.094 / 0.1 * (v1 - 0.11 / 0.1 * std::log1p(0.1 * v1 / 0.11));
  EXPECT_NEAR(plant.position_m() - x1, d, 1e-15);
}

TEST(PlantFriction, CoulombDecayOfSpringMassLosesTwoCOverKPerHalfCycle) {
  // m x'' + k x + c sgn(x') = 0 from rest at x0 = 10.5 c/k: turning points at
  // ±(x0 - 2 j c/k); it sticks at the first one with |x| <= c/k, i.e. -0.5 c/k.
  PlantParameters p;
  p.m_kg = 0.1;
  p.c_N = 0.1;
  p.human.k_h_N_per_m = 400.0;
  const double ck = 0.1 / 400.0;
  p.x0_m = 10.5 * ck;
  Plant plant(p);
  double extreme = 0.0;
  for (int i = 0; i < 2000; ++i) {
    plant.Advance();
    extreme = std::max(extreme, std::abs(plant.position_m()));
  }
  EXPECT_TRUE(plant.stuck());
  EXPECT_NEAR(plant.position_m(), -0.5 * ck, 1e-12 * p.x0_m);
  EXPECT_EQ(plant.friction_events(), 5u);  // four reversals and the final stick
  EXPECT_LE(extreme, 10.5 * ck * (1 + 1e-12));
  // All the initial spring energy went into friction: ½k x0² - ½k x_end² = c × path.
  const double e0 = 0.5 * 400 * p.x0_m * p.x0_m;
  const double e1 = 0.5 * 400 * plant.position_m() * plant.position_m();
  EXPECT_NEAR(e0 - e1, plant.friction_work_J(), 1e-12 * e0);
}

TEST(PlantFriction, ClosedFormAndBracketedCoupledEventsAgree) {
  // The same stick-slip run with a hand impedance, events located in closed
  // form (default) and by bracketing + Illinois to 1e-15 s: same trajectory.
  PlantParameters p;
  p.m_kg = 0.094;
  p.b_Ns_per_m = 0.1;
  p.c_N = 0.11;
  p.human.m_h_kg = 0.05;
  p.human.b_h_Ns_per_m = 1.0;
  p.human.k_h_N_per_m = 100.0;
  for (int i = 0; i < 1000; ++i) p.human.force_schedule_N.push_back(i % 2 ? -0.3 : 0.3);
  PlantOptions bracketed;
  bracketed.event_tolerance_s = 1e-15;
  bracketed.event_substeps = 4;
  Plant a(p), b(p, bracketed);
  for (int i = 0; i < 1000; ++i) {
    a.SetCommand(-30 * a.position_m());
    b.SetCommand(-30 * b.position_m());
    a.Advance();
    b.Advance();
    ASSERT_NEAR(a.position_m(), b.position_m(), 1e-13) << i;
  }
  EXPECT_GE(a.friction_events(), 999u);  // a reversal in every sample
  EXPECT_EQ(a.friction_events(), b.friction_events());
}

TEST(PlantFreeDecay, UnderdampedMatchesAnalyticSolutionAndEnvelope) {
  // (m + m_h) x'' + (b + b_h) x' + k_h x = 0, x(0) = x0: x = e^{-σt}(x0 cos ω_d t + σ x0/ω_d sin ω_d t).
  PlantParameters p;
  p.m_kg = 0.094;
  p.b_Ns_per_m = 0.1;
  p.human.k_h_N_per_m = 500.0;
  p.x0_m = 0.002;
  Plant plant(p);
  const double M = 0.094, sigma = 0.1 / (2 * M), wd = std::sqrt(500.0 / M - sigma * sigma);
  const double amp = 0.002 * std::sqrt(1 + sigma * sigma / (wd * wd));
  for (int i = 0; i < 5000; ++i) {
    plant.Advance();
    const double t = plant.time_s();
    const double env = amp * std::exp(-sigma * t);
    const double x = std::exp(-sigma * t) * 0.002 * (std::cos(wd * t) + sigma / wd * std::sin(wd * t));
    ASSERT_NEAR(plant.position_m(), x, 1e-12 * 0.002) << "t = " << t;
    ASSERT_LE(std::abs(plant.position_m()), env * (1 + 1e-12));
  }
}

TEST(PlantEnergy, PassiveRunDissipatesExactlyTheLostEnergy) {
  // No control: the mechanical energy lost equals ∫ b v² dt + c × path length.
  PlantParameters p;
  p.m_kg = 0.094;
  p.b_Ns_per_m = 0.1;
  p.c_N = 0.3;
  p.T_s = 1e-5;
  p.human.k_h_N_per_m = 300.0;
  p.human.b_h_Ns_per_m = 0.05;
  p.v0_m_s = 0.5;
  Plant plant(p);
  const double M = 0.094, beta = 0.15, k = 300.0;
  const auto energy = [&] {
    return 0.5 * M * plant.velocity_m_s() * plant.velocity_m_s() +
           0.5 * k * plant.position_m() * plant.position_m();
  };
  const double e0 = energy();
  std::vector<double> v{plant.velocity_m_s()};
  for (int i = 0; i < 40000; ++i) {
    plant.Advance();
    v.push_back(plant.velocity_m_s());
  }
  EXPECT_TRUE(plant.stuck());
  EXPECT_GE(plant.friction_events(), 5u);
  double damp = 0.0;  // composite Simpson of β v²
  for (std::size_t i = 0; i + 2 < v.size(); i += 2) {
    damp += p.T_s / 3 * beta * (v[i] * v[i] + 4 * v[i + 1] * v[i + 1] + v[i + 2] * v[i + 2]);
  }
  EXPECT_NEAR(e0 - energy(), damp + plant.friction_work_J(), 2e-6 * e0);
}

TEST(PlantExtremes, TenMicrosecondsStiffLightAndLargeFrictionStayFinite) {
  // T = 10 µs, K = 1e5 N/m on m = 1 g (b = 1 Ns/m > K T/2 keeps the sampled spring passive).
  PlantParameters p;
  p.m_kg = 1e-3;
  p.b_Ns_per_m = 1.0;
  p.T_s = 1e-5;
  p.v0_m_s = 0.1;
  for (double c : {0.0, 0.01}) {
    p.c_N = c;
    Plant plant(p);
    double peak = 0.0, late = 0.0;
    for (int i = 0; i < 100000; ++i) {
      plant.SetCommand(-1e5 * plant.measured_position_m());
      plant.Advance();
      ASSERT_TRUE(std::isfinite(plant.position_m())) << "c = " << c << ", step " << i;
      if (i < 1000) peak = std::max(peak, std::abs(plant.position_m()));
      if (i > 90000) late = std::max(late, std::abs(plant.position_m()));
    }
    if (c == 0.0) {
      EXPECT_LT(late, 1e-6 * peak);  // decays like the linear discrete loop
    } else {
      EXPECT_TRUE(plant.stuck());  // friction holds it where |K x| <= c
      EXPECT_LE(late, c / 1e5);
    }
  }
  // c large: always stuck. The impulse stops within the first sample, exactly.
  p.c_N = 1e3;
  p.x0_m = 1e-3;
  Plant plant(p);
  plant.Advance();
  const double x1 = plant.position_m();
  EXPECT_TRUE(plant.stuck());
  EXPECT_NEAR(x1 - 1e-3, 1e-3 * 0.1 * 0.1 / 1e3 / 2 * 1e3 * 1e-3, 1e-9);  // ≈ m v0²/(2c)
  for (int i = 0; i < 100000; ++i) {
    plant.SetCommand(-1e5 * plant.measured_position_m());  // 100 N < c
    plant.Advance();
  }
  EXPECT_EQ(plant.position_m(), x1);
}

TEST(PlantQuantization, EncoderFollowsFig3Mapping) {
  // counts = floor(x/Δ + κ): the error x̂ - x switches between κΔ and (κ-1)Δ
  // across the boundary x = (j - κ)Δ.
  const double d = 1.5e-3;
  for (double kappa : {0.0, 0.3, 0.5, 1.0}) {
    const double boundary = (2 - kappa) * d;
    const double above = QuantizePosition(boundary + 1e-12, d, kappa) * d - boundary;
    const double below = QuantizePosition(boundary - 1e-12, d, kappa) * d - boundary;
    EXPECT_NEAR(above, kappa * d, 1e-11) << kappa;
    EXPECT_NEAR(below, (kappa - 1) * d, 1e-11) << kappa;
  }
  PlantParameters p;
  p.delta_m = d;
  p.kappa = 0.5;
  p.x0_m = 2.4e-3;
  Plant plant(p);
  EXPECT_EQ(plant.encoder_counts(), 2);
  EXPECT_DOUBLE_EQ(plant.measured_position_m(), 3e-3);
}

TEST(PlantActuator, SaturationAndDelayLine) {
  PlantParameters p;
  p.m_kg = 1.0;
  p.max_force_N = 2.0;
  p.td_s = 2e-3;
  Plant plant(p);
  plant.SetCommand(5.0);
  EXPECT_EQ(plant.command_N(), 2.0);
  plant.Advance();
  plant.SetCommand(0.0);
  plant.Advance();
  EXPECT_EQ(plant.velocity_m_s(), 0.0);  // the command arrives t_d = 2 T later
  plant.Advance();
  EXPECT_NEAR(plant.velocity_m_s(), 2.0 * 1e-3, 1e-15);
}

TEST(PlantHuman, ExogenousForceScheduleAndHumanForce) {
  // F_ext alone on a free mass: the device feels F_h = F_ext.
  PlantParameters p;
  p.m_kg = 0.1;
  p.human.force_schedule_N = {0.0, 1.0, 1.0, 0.0};
  Plant plant(p);
  EXPECT_EQ(plant.human_force_N(), 0.0);
  plant.Advance();
  plant.Advance();
  EXPECT_EQ(plant.human_force_N(), 1.0);
  EXPECT_NEAR(plant.velocity_m_s(), 1.0 * 1e-3 / 0.1, 1e-15);
  // A hand spring at rest pulls with -k_h (x - x_hand).
  PlantParameters q;
  q.human.k_h_N_per_m = 100.0;
  q.c_N = 1.0;
  q.x0_m = 0.002;
  Plant held(q);
  held.Advance();
  EXPECT_NEAR(held.human_force_N(), -0.2, 1e-15);
}

TEST(PlantValidation, BadInputNamesTheValue) {
  PlantParameters p;
  p.delta_m = -1e-3;
  try {
    Plant plant(p);
    FAIL() << "negative delta accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "quantization delta must be non-negative and finite, got -0.001 m");
  }
  p.delta_m = 1e-3;
  p.kappa = 1.5;
  try {
    Plant plant(p);
    FAIL() << "kappa 1.5 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "encoder initialization kappa must be in [0, 1] (Fig. 3), got 1.5");
  }
  p.kappa = 0.5;
  p.human.force_schedule_N = {0.0, std::nan("")};
  try {
    Plant plant(p);
    FAIL() << "NaN human force accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "human force schedule entry 1 must be finite, got nan N");
  }
  PlantOptions o;
  o.event_substeps = 0;
  p.human.force_schedule_N.clear();
  try {
    Plant plant(p, o);
    FAIL() << "0 substeps accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "event_substeps must be in [1, 1000000], got 0");
  }
}

}  // namespace
}  // namespace hapticrig

namespace hapticrig {
namespace {

// Found by fuzz_device_uri: a huge (finite) human force drove x to ~1e127 m and
// the count conversion was undefined. A counter saturates instead.
TEST(QuantizePositionTest, SaturatesFarOutsideTheCounterRangeAndOnNaN) {
  constexpr auto kMax = std::numeric_limits<std::int64_t>::max();
  constexpr auto kMin = std::numeric_limits<std::int64_t>::min();
  EXPECT_EQ(QuantizePosition(1e127, 52.5e-6, 0.5), kMax);
  EXPECT_EQ(QuantizePosition(-1e127, 52.5e-6, 0.5), kMin);
  EXPECT_EQ(QuantizePosition(std::nan(""), 52.5e-6, 0.5), kMin);
  EXPECT_EQ(QuantizePosition(1.0, 1e-3, 0.5), 1000);
}

}  // namespace
}  // namespace hapticrig
