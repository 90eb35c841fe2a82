// Physics checks of the opt-in plant elements (cpp/src/plant/plant.cc):
// structural mode, amplifier lag, stiction, encoder jitter; and that with all
// of them absent the plant is bit-for-bit the rigid plant it was before them.
#include <cmath>
#include <complex>
#include <string>
#include <utility>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "hapticrig/plant/plant.h"

namespace hapticrig {
namespace {

// One closed-loop run: spring-damper K x + B v̂ on the measured position
// (backward difference, no filter), software delay none, plus an optional
// exogenous force schedule. Records every sample of every observable.
struct Trace {
  std::vector<double> x, v, xhat, fh, work;
  std::vector<std::uint64_t> events;
};

Trace RunScene(Plant& plant, double K, double B, int steps) {
  Trace t;
  double xprev = plant.measured_position_m();
  for (int i = 0; i < steps; ++i) {
    if (i > 0) plant.Advance();
    const double xm = plant.measured_position_m();
    t.x.push_back(plant.position_m());
    t.v.push_back(plant.velocity_m_s());
    t.xhat.push_back(xm);
    t.fh.push_back(plant.human_force_N());
    t.work.push_back(plant.friction_work_J());
    t.events.push_back(plant.friction_events());
    const double vhat = (xm - xprev) / plant.parameters().T_s;
    xprev = xm;
    plant.SetCommand(-(K * xm + B * vhat));
  }
  return t;
}

// FNV-1a over the bytes of every recorded double and counter.
std::uint64_t Hash(const Trace& t) {
  std::uint64_t h = 1469598103934665603ull;
  const auto add = [&](const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) {
      h ^= b[i];
      h *= 1099511628211ull;
    }
  };
  for (const auto* v : {&t.x, &t.v, &t.xhat, &t.fh, &t.work}) add(v->data(), v->size() * sizeof(double));
  add(t.events.data(), t.events.size() * sizeof(std::uint64_t));
  return h;
}

// Rigid scenes covering every code path of the rigid plant: spring or not,
// friction or not, delay none / integer / fractional, closed-form or
// bracketed coupled events.
struct RigidScene {
  PlantParameters p;
  PlantOptions o;
  double K, B;
};

std::vector<RigidScene> RigidScenes() {
  std::vector<RigidScene> s;
  PlantParameters base;
  base.m_kg = 0.094;
  base.b_Ns_per_m = 0.1;
  base.T_s = 1e-3;
  {  // 0: uncoupled, friction, encoder, integer delay, stick-slip push schedule
    RigidScene r{base, {}, 300.0, 0.2};
    r.p.c_N = 0.11;
    r.p.delta_m = 52.5e-6;
    r.p.td_s = 5e-3;
    r.p.x0_m = 0.01;
    for (int i = 0; i < 3000; ++i) r.p.human.force_schedule_N.push_back(0.4 * std::sin(0.013 * i));
    s.push_back(r);
  }
  {  // 1: frictionless, ideal sensor, no delay, initial velocity
    RigidScene r{base, {}, 200.0, 0.0};
    r.p.v0_m_s = 0.1;
    s.push_back(r);
  }
  {  // 2: coupled hand, friction, fractional delay
    RigidScene r{base, {}, 350.0, 0.5};
    r.p.c_N = 0.05;
    r.p.delta_m = 1e-5;
    r.p.td_s = 2.5e-3;
    r.p.x0_m = 0.02;
    r.p.human.m_h_kg = 0.05;
    r.p.human.b_h_Ns_per_m = 0.5;
    r.p.human.k_h_N_per_m = 150.0;
    r.p.human.hand_position_m = 0.005;
    s.push_back(r);
  }
  {  // 3: coupled, bracketed events, integer delay, square push
    RigidScene r{base, {}, 100.0, 0.3};
    r.p.c_N = 0.11;
    r.p.td_s = 2e-3;
    r.p.human.m_h_kg = 0.02;
    r.p.human.b_h_Ns_per_m = 0.05;
    r.p.human.k_h_N_per_m = 2000.0;
    for (int i = 0; i < 3000; ++i) r.p.human.force_schedule_N.push_back((i / 50) % 2 ? 0.4 : -0.4);
    r.o.event_tolerance_s = 1e-12;
    r.o.event_substeps = 4;
    s.push_back(r);
  }
  {  // 4: uncoupled, friction, fractional delay, free ring-down inside the zero interval
    RigidScene r{base, {}, 350.0, 0.2};
    r.p.c_N = 0.11;
    r.p.delta_m = 52.5e-6;
    r.p.td_s = 1.5e-3;
    r.p.x0_m = 0.02;
    s.push_back(r);
  }
  {  // 5: coupled, frictionless, no delay, constant push
    RigidScene r{base, {}, 50.0, 0.1};
    r.p.human.k_h_N_per_m = 400.0;
    r.p.human.force_N = 0.3;
    s.push_back(r);
  }
  return s;
}

// Hashes of the traces of RigidScenes() recorded from the plant before the
// elements existed (commit 6b39b39, GCC 12, x86-64, -O2/-O3): a rigid scene's
// every double is what it was then.
constexpr std::uint64_t kRigidHashBefore[] = {
    16702816168563624492ull, 4485905483702240893ull, 11571710630906902465ull,
    12560689077257572325ull, 15494426457217604194ull, 11713906417166382783ull};

TEST(PlantRigidPath, AllElementsAbsentIsBitForBitThePlantBeforeThem) {
#if !defined(__x86_64__)
  GTEST_SKIP() << "hashes recorded on x86-64 (no FMA contraction); other targets round differently";
#endif
  const auto scenes = RigidScenes();
  for (std::size_t i = 0; i < scenes.size(); ++i) {
    Plant plant(scenes[i].p, scenes[i].o);
    const Trace t = RunScene(plant, scenes[i].K, scenes[i].B, 3000);
    EXPECT_EQ(Hash(t), kRigidHashBefore[i]) << "scene " << i;
  }
}

TEST(PlantRigidPath, NeutralElementKeysStayOnTheRigidPathBitForBit) {
  // c_static = c and enc_jitter_counts = 0 are "no stiction, no jitter": the
  // same code path, the same doubles.
  for (const auto& sc : RigidScenes()) {
    PlantParameters q = sc.p;
    q.elements.c_static_N = q.c_N;
    q.seed = 12345;
    Plant a(sc.p, sc.o), b(q, sc.o);
    EXPECT_FALSE(b.general_path());
    EXPECT_EQ(Hash(RunScene(a, sc.K, sc.B, 3000)), Hash(RunScene(b, sc.K, sc.B, 3000)));
  }
}

TEST(PlantGeneralPath, RigidScenesAgreeWithTheClosedFormPath) {
  // The general path (full linear state, expm maps, events bracketed and
  // refined by Illinois to rounding) integrates the same rigid plant as the
  // closed forms: same stick/slip events, positions equal to 1e-9 of the
  // trajectory's scale over 3 s of stick-slip, spring-coupled and delayed scenes.
  const auto scenes = RigidScenes();
  for (std::size_t i = 0; i < scenes.size(); ++i) {
    PlantOptions og = scenes[i].o;
    og.general_path = true;
    Plant a(scenes[i].p, scenes[i].o), b(scenes[i].p, og);
    ASSERT_TRUE(b.general_path());
    const Trace ta = RunScene(a, scenes[i].K, scenes[i].B, 3000);
    const Trace tb = RunScene(b, scenes[i].K, scenes[i].B, 3000);
    double scale = 0.0, err = 0.0;
    for (std::size_t k = 0; k < ta.x.size(); ++k) {
      scale = std::max(scale, std::abs(ta.x[k]));
      err = std::max(err, std::abs(ta.x[k] - tb.x[k]));
    }
    EXPECT_LE(err, 1e-9 * scale) << "scene " << i;
    // (The closed-form uncoupled path counts a stop-and-reverse inside one
    // sample as two events, the general path as one: counts are not compared.)
    if (scenes[i].p.c_N > 0) {
      EXPECT_GT(tb.events.back(), 10u) << "scene " << i;
    }
    EXPECT_NEAR(ta.work.back(), tb.work.back(), 1e-9 * std::max(1e-12, ta.work.back())) << "scene " << i;
  }
}

PlantParameters ModeDevice(double f_hz, double zeta, double ratio) {
  PlantParameters p;
  p.m_kg = 0.094;
  p.b_Ns_per_m = 0.0;
  p.T_s = 1e-3;
  p.elements.mode_f_hz = f_hz;
  p.elements.mode_zeta = zeta;
  p.elements.mode_mass_ratio = ratio;
  return p;
}

// Natural frequency [Hz] and damping ratio of the sampled free ring-down d_k
// from the least-squares AR(2) fit d_{k+1} = a1 d_k + a2 d_{k-1}: the poles
// z = e^{sT} of a sampled damped sinusoid satisfy it exactly.
std::pair<double, double> RingDownPole(const std::vector<double>& d, double T) {
  Eigen::MatrixXd X(d.size() - 2, 2);
  Eigen::VectorXd y(d.size() - 2);
  for (std::size_t k = 1; k + 1 < d.size(); ++k) {
    X(k - 1, 0) = d[k];
    X(k - 1, 1) = d[k - 1];
    y(k - 1) = d[k + 1];
  }
  const Eigen::Vector2d a = X.colPivHouseholderQr().solve(y);
  // z² - a1 z - a2 = 0, complex pair: |z|² = -a2, cos(arg z) = a1 / (2|z|).
  const double rz = std::sqrt(-a(1));
  const double th = std::acos(a(0) / (2.0 * rz));
  const std::complex<double> s(std::log(rz) / T, th / T);
  return {std::abs(s) / (2.0 * M_PI), -s.real() / std::abs(s)};
}

TEST(PlantMode, FreeFreeRingDownHasTheModeFrequencyAndDamping) {
  // b = c = 0, nobody touching: after a one-sample 1 N kick on the motor side
  // the deflection x1 - x2 rings at the free-free mode s = -ζω ± jω√(1-ζ²),
  // ω = 2π mode_f_hz, while the centre of mass drifts. The pole fitted to the
  // sampled ring-down gives mode_f_hz and ζ to 1e-6 relative (below and above
  // the 500 Hz Nyquist frequency: aliased samples keep |s| once unfolded).
  for (const double f : {80.0, 230.0}) {
    for (const double zeta : {0.0, 0.05}) {
      Plant plant(ModeDevice(f, zeta, 0.3));
      plant.SetCommand(1.0);
      plant.Advance();
      plant.SetCommand(0.0);
      std::vector<double> d;
      for (int i = 0; i < 400; ++i) {
        plant.Advance();
        d.push_back(plant.position_m() - plant.handle_position_m());
      }
      const auto [fn, zn] = RingDownPole(d, 1e-3);
      EXPECT_NEAR(fn, f, 1e-6 * f) << "f " << f << " zeta " << zeta;
      EXPECT_NEAR(zn, zeta, 1e-6 * std::max(zeta, 1.0)) << "f " << f << " zeta " << zeta;
      // Momentum: total m v_cm = impulse 1 N x 1 ms (b = 0, no friction), to
      // the rounding accumulated over 400 steps of the stiff pair.
      const double r = 0.3, m = 0.094;
      const double p = (1 - r) * m * plant.velocity_m_s() + r * m * plant.handle_velocity_m_s();
      EXPECT_NEAR(p, 1e-3, 1e-10 * 1e-3);
    }
  }
}

TEST(PlantMode, MassRatioSplitsTheTotalMassAndTheHandHoldsTheHandle) {
  // A constant 0.5 N on the motor side of an undamped pair: the centre of
  // mass accelerates at F/m with m the total mass, whatever the split.
  PlantParameters p = ModeDevice(100.0, 0.1, 0.4);
  Plant plant(p);
  plant.SetCommand(0.5);
  for (int i = 0; i < 200; ++i) plant.Advance();
  const double t = plant.time_s();
  const double xcm = 0.6 * plant.position_m() + 0.4 * plant.handle_position_m();
  EXPECT_NEAR(xcm, 0.5 / 0.094 * t * t / 2.0, 1e-12);
  // A hand spring on the handle side: static deflection of the structural
  // spring is F/k_m, and the handle rests at F/k_h (equilibrium, damped).
  p.human.k_h_N_per_m = 200.0;
  p.b_Ns_per_m = 2.0;
  p.human.b_h_Ns_per_m = 2.0;
  Plant held(p);
  held.SetCommand(0.5);
  for (int i = 0; i < 20000; ++i) held.Advance();
  const double mu = 0.4 * 0.6 * 0.094, w = 2 * M_PI * 100.0;
  EXPECT_NEAR(held.handle_position_m(), 0.5 / 200.0, 1e-12);
  EXPECT_NEAR(held.position_m() - held.handle_position_m(), 0.5 / (w * w * mu), 1e-12);
  EXPECT_NEAR(held.human_force_N(), -0.5, 1e-9);  // the hand pushes back with the full force
}

TEST(PlantAmplifier, StepResponseIsFirstOrderAtTheSamples) {
  // Command step u = 1 N at t = 0: F_a(kT) = 1 - exp(-kT 2π bw) at every
  // sample, and the rigid mass (b = 0) integrates it twice:
  // x(t) = (1/m) [t²/2 - t/ω + (1 - e^{-ωt})/ω²].
  PlantParameters p;
  p.m_kg = 0.094;
  p.T_s = 1e-3;
  p.elements.amp_bw_hz = 60.0;
  Plant plant(p);
  const double w = 2 * M_PI * 60.0;
  plant.SetCommand(1.0);
  for (int k = 1; k <= 100; ++k) {
    plant.Advance();
    const double t = k * 1e-3;
    ASSERT_NEAR(plant.actuator_force_N(), -std::expm1(-w * t), 1e-14) << "sample " << k;
    const double x = (t * t / 2 - t / w - std::expm1(-w * t) / (w * w)) / p.m_kg;
    ASSERT_NEAR(plant.position_m(), x, 1e-12 * std::max(x, 1e-6)) << "sample " << k;
  }
}

TEST(PlantStiction, HoldsBelowBreakawayAndBreaksAwayAbove) {
  // c = 0.1 N sliding, c_static = 0.2 N breakaway, b = 0, from rest.
  PlantParameters p;
  p.m_kg = 0.094;
  p.T_s = 1e-3;
  p.c_N = 0.1;
  p.elements.c_static_N = 0.2;
  for (const bool general : {false, true}) {
    PlantOptions o;
    o.general_path = general;
    // 0.19 N > c but < c_static: stuck for 1e4 samples, x exactly 0.
    p.human.force_N = 0.19;
    Plant hold(p, o);
    for (int i = 0; i < 10000; ++i) hold.Advance();
    EXPECT_EQ(hold.position_m(), 0.0) << "general " << general;
    EXPECT_TRUE(hold.stuck());
    EXPECT_EQ(hold.friction_events(), 0u);
    // 0.21 N > c_static: breaks away at once and slides against c:
    // x = (F - c) t² / 2m.
    p.human.force_N = 0.21;
    Plant slide(p, o);
    for (int i = 0; i < 100; ++i) slide.Advance();
    const double t = slide.time_s();
    EXPECT_NEAR(slide.position_m(), (0.21 - 0.1) * t * t / (2 * p.m_kg), 1e-14) << general;
    // Karnopp re-stick: moving left at 0.05 m/s against +0.15 N (c < 0.15 <
    // c_static) it stops at t* = m v0 / (F + c) and stays stuck (without
    // stiction it would reverse).
    p.human.force_N = 0.15;
    p.v0_m_s = -0.05;
    Plant stop(p, o);
    for (int i = 0; i < 1000; ++i) stop.Advance();
    const double ts = p.m_kg * 0.05 / 0.25;
    EXPECT_NEAR(stop.position_m(), -0.05 * ts + 0.25 / p.m_kg * ts * ts / 2, 1e-15) << general;
    EXPECT_TRUE(stop.stuck());
    EXPECT_EQ(stop.friction_events(), 1u);
    p.v0_m_s = 0.0;
  }
}

TEST(PlantStiction, BreakawayUnderAmplifierLagAtTheExactInstant) {
  // A 0.5 N command through a 20 Hz amplifier: F_a = 0.5 (1 - e^{-ωt})
  // reaches c_static = 0.3 N at t_b = -ln(1 - 0.3/0.5)/ω; the mass then
  // slides against c = 0.1 N: x(t) = ∫∫ (F_a - c)/m from t_b, in closed form.
  PlantParameters p;
  p.m_kg = 0.094;
  p.T_s = 1e-3;
  p.c_N = 0.1;
  p.elements.c_static_N = 0.3;
  p.elements.amp_bw_hz = 20.0;
  Plant plant(p);
  const double w = 2 * M_PI * 20.0, F = 0.5;
  const double tb = -std::log1p(-0.3 / F) / w;
  plant.SetCommand(F);
  const auto G = [&](double t) {  // ∫∫ F_a from 0: F (t²/2 - t/ω + (1 - e^{-ωt})/ω²)
    return F * (t * t / 2 - t / w - std::expm1(-w * t) / (w * w));
  };
  const auto Gd = [&](double t) { return F * (t + std::expm1(-w * t) / w); };  // ∫ F_a
  for (int k = 1; k <= 40; ++k) {
    plant.Advance();
    const double t = k * 1e-3;
    if (t <= tb) {
      ASSERT_EQ(plant.position_m(), 0.0) << "sample " << k;
      continue;
    }
    const double dt = t - tb;
    const double x = (G(t) - G(tb) - Gd(tb) * dt - 0.1 * dt * dt / 2) / p.m_kg;
    ASSERT_NEAR(plant.position_m(), x, 1e-13) << "sample " << k;
  }
  EXPECT_EQ(plant.friction_events(), 1u);
}

double NormalCdf(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }

TEST(PlantJitter, FlickerNearAnEdgeFollowsTheGaussianSigma) {
  // A mass at rest a distance d counts above the edge x = (j - κ)Δ reads
  // count j - 1 when the draw n σ < -d: probability Φ(-d/σ). Over 20000
  // samples the fraction is within 4 binomial standard deviations, and the
  // variance of x̂/Δ - x/Δ is σ² + 1/12 (Sheppard) for σ = 2 counts.
  const double delta = 1e-5, sigma = 0.3;
  for (const double d : {0.05, 0.2, 0.5}) {
    PlantParameters p;
    p.m_kg = 0.094;
    p.T_s = 1e-3;
    p.c_N = 0.1;  // held still by friction
    p.delta_m = delta;
    p.x0_m = (7 - 0.5 + d) * delta;
    p.elements.enc_jitter_counts = sigma;
    p.seed = 7;
    Plant plant(p);
    const int n = 20000;
    int low = 0;
    for (int i = 0; i < n; ++i) {
      plant.Advance();
      const auto c = plant.encoder_counts();
      ASSERT_LE(std::abs(c - 7), 3) << "a 0.3-count jitter read " << c;
      low += c < 7;
    }
    EXPECT_EQ(plant.position_m(), p.x0_m);  // the true state is untouched
    const double prob = NormalCdf(-d / sigma);
    EXPECT_NEAR(static_cast<double>(low) / n, prob, 4 * std::sqrt(prob * (1 - prob) / n)) << d;
  }
  PlantParameters p;
  p.m_kg = 0.094;
  p.c_N = 0.1;
  p.delta_m = delta;
  p.x0_m = 0.123456e-3;
  p.elements.enc_jitter_counts = 2.0;
  Plant plant(p);
  const int n = 40000;
  double s1 = 0, s2 = 0;
  for (int i = 0; i < n; ++i) {
    plant.Advance();
    const double e = plant.measured_position_m() / delta - p.x0_m / delta;
    s1 += e;
    s2 += e * e;
  }
  const double var = s2 / n - (s1 / n) * (s1 / n);
  const double want = 4.0 + 1.0 / 12.0;
  EXPECT_NEAR(var, want, 4 * want * std::sqrt(2.0 / n));
}

TEST(PlantJitter, SeededAndRepeatableFromReset) {
  PlantParameters p;
  p.m_kg = 0.094;
  p.delta_m = 1e-5;
  p.v0_m_s = 1e-3;
  p.elements.enc_jitter_counts = 0.5;
  p.seed = 3;
  const auto counts = [](Plant& plant) {
    std::vector<std::int64_t> c;
    for (int i = 0; i < 500; ++i) {
      c.push_back(plant.encoder_counts());
      plant.Advance();
    }
    return c;
  };
  Plant a(p), b(p);
  const auto ca = counts(a);
  EXPECT_EQ(ca, counts(b));
  a.Reset();
  EXPECT_EQ(ca, counts(a));
  p.seed = 4;
  Plant c(p);
  EXPECT_NE(ca, counts(c));
}

// Reference: classical RK4 of the continuous model with `sub` steps per
// sample, the held (delayed) command and the hand written out here.
struct RefState {
  double x1, v1, x2, v2, fa;
};

TEST(PlantGeneralPath, ExactZohMatchesAFineSubstepReference) {
  // Mode 150 Hz ζ 0.03 r 0.35, amplifier 80 Hz, b, a hand (m_h, b_h, k_h,
  // x_hand) on the handle, t_d = 1.5 T, a spring-damper law, no friction: the
  // exact ZOH samples agree with RK4 at 4000 substeps per sample to 1e-10
  // of the trajectory's scale.
  PlantParameters p = ModeDevice(150.0, 0.03, 0.35);
  p.b_Ns_per_m = 0.1;
  p.elements.amp_bw_hz = 80.0;
  p.td_s = 1.5e-3;
  p.human.m_h_kg = 0.05;
  p.human.b_h_Ns_per_m = 0.4;
  p.human.k_h_N_per_m = 120.0;
  p.human.hand_position_m = 0.002;
  p.x0_m = 0.01;
  Plant plant(p);
  const double K = 300, B = 0.5, T = 1e-3, m = 0.094, r = 0.35;
  const double mu = r * (1 - r) * m, w = 2 * M_PI * 150.0;
  const double km = w * w * mu, bm = 2 * 0.03 * w * mu, m1 = (1 - r) * m, m2 = r * m + 0.05;
  const double wa = 2 * M_PI * 80.0;
  const auto deriv = [&](const RefState& s, double u) {
    RefState d;
    d.x1 = s.v1;
    d.v1 = (s.fa - 0.1 * s.v1 - km * (s.x1 - s.x2) - bm * (s.v1 - s.v2)) / m1;
    d.x2 = s.v2;
    d.v2 = (-km * (s.x2 - s.x1) - bm * (s.v2 - s.v1) - 0.4 * s.v2 - 120.0 * (s.x2 - 0.002)) / m2;
    d.fa = wa * (u - s.fa);
    return d;
  };
  const auto rk4 = [&](RefState& s, double u, double h, int n) {
    const auto add = [](const RefState& a, const RefState& b, double k) {
      return RefState{a.x1 + k * b.x1, a.v1 + k * b.v1, a.x2 + k * b.x2, a.v2 + k * b.v2,
                      a.fa + k * b.fa};
    };
    for (int i = 0; i < n; ++i) {
      const RefState k1 = deriv(s, u), k2 = deriv(add(s, k1, h / 2), u),
                     k3 = deriv(add(s, k2, h / 2), u), k4 = deriv(add(s, k3, h), u);
      s = add(s, RefState{k1.x1 + 2 * k2.x1 + 2 * k3.x1 + k4.x1, k1.v1 + 2 * k2.v1 + 2 * k3.v1 + k4.v1,
                          k1.x2 + 2 * k2.x2 + 2 * k3.x2 + k4.x2, k1.v2 + 2 * k2.v2 + 2 * k3.v2 + k4.v2,
                          k1.fa + 2 * k2.fa + 2 * k3.fa + k4.fa},
              h / 6);
    }
  };
  RefState s{0.01, 0.0, 0.01, 0.0, 0.0};
  std::vector<double> cmd;
  double xprev = 0.01, err = 0.0, scale = 0.0;
  const int sub = 4000;
  for (int i = 0; i < 400; ++i) {
    if (i > 0) {
      plant.Advance();
      // t_d = 1.5 T: c_{i-2} over the first half of [t_{i-1}, t_i), c_{i-1} over the second.
      const int j = i - 1;
      const double u1 = j - 2 >= 0 ? cmd[j - 2] : 0.0, u2 = j - 1 >= 0 ? cmd[j - 1] : 0.0;
      rk4(s, u1, T / 2 / sub, sub);
      rk4(s, u2, T / 2 / sub, sub);
    }
    err = std::max({err, std::abs(plant.position_m() - s.x1), std::abs(plant.handle_position_m() - s.x2)});
    scale = std::max(scale, std::abs(s.x1));
    const double x = plant.position_m();
    const double u = -(K * x + B * (x - xprev) / T);
    xprev = x;
    cmd.push_back(u);
    plant.SetCommand(u);
  }
  EXPECT_LE(err, 1e-10 * scale);
  EXPECT_NEAR(plant.actuator_force_N(), s.fa, 1e-10 * std::max(1.0, std::abs(s.fa)));
}

TEST(PlantGeneralPath, ModeWithFrictionDissipatesExactlyTheLostEnergy) {
  // Energy balance with a mode and Coulomb friction (b = 0, ζ = 0, no law):
  // after a one-sample 3 N kick, kinetic + structural spring energy lost =
  // friction work c ∫|x1'| dt, which the plant sums from the exact
  // event-split slides; to 1e-10 of the energy over a ring-down with many
  // stick/slip events (the motor side sticks while the handle rings).
  PlantParameters p = ModeDevice(60.0, 0.0, 0.4);
  p.c_N = 0.05;
  p.elements.c_static_N = 0.08;
  Plant plant(p);
  plant.SetCommand(3.0);
  plant.Advance();
  plant.SetCommand(0.0);
  const double w0 = plant.friction_work_J();
  const double r = 0.4, m = 0.094, w = 2 * M_PI * 60.0, km = w * w * r * (1 - r) * m;
  const auto energy = [&] {
    const double d = plant.position_m() - plant.handle_position_m();
    return 0.5 * (1 - r) * m * plant.velocity_m_s() * plant.velocity_m_s() +
           0.5 * r * m * plant.handle_velocity_m_s() * plant.handle_velocity_m_s() + 0.5 * km * d * d;
  };
  const double e0 = energy();
  for (int i = 0; i < 2000; ++i) {
    plant.Advance();
    ASSERT_NEAR(e0 - energy(), plant.friction_work_J() - w0, 1e-10 * e0) << "sample " << i;
  }
  EXPECT_GT(plant.friction_events(), 10u);
}

TEST(PlantGeneralPath, ModeStickSlipEventsDoNotDependOnTheSubIntervals) {
  // Mode 80 Hz, stiction, a ±0.6 N 50 Hz square press on the handle and a
  // spring-damper law: the motor side sticks, breaks away and stops again
  // while the handle rings. Bracketing on the default sub-intervals and on
  // 64 per sample finds the same events: trajectories equal to 1e-9 of their
  // scale (a missed pair of events would show as a jump).
  PlantParameters p = ModeDevice(80.0, 0.05, 0.3);
  p.b_Ns_per_m = 0.1;
  p.c_N = 0.11;
  p.elements.c_static_N = 0.15;
  p.td_s = 2e-3;
  for (int i = 0; i < 1500; ++i) p.human.force_schedule_N.push_back((i / 10) % 2 ? -0.6 : 0.6);
  PlantOptions fine;
  fine.event_substeps = 64;
  Plant a(p), b(p, fine);
  EXPECT_EQ(a.general_substeps(), 2);
  EXPECT_EQ(b.general_substeps(), 64);
  const Trace ta = RunScene(a, 150.0, 0.3, 1500), tb = RunScene(b, 150.0, 0.3, 1500);
  double scale = 0.0, err = 0.0;
  for (std::size_t k = 0; k < ta.x.size(); ++k) {
    scale = std::max(scale, std::abs(ta.x[k]));
    err = std::max(err, std::abs(ta.x[k] - tb.x[k]));
  }
  EXPECT_LE(err, 1e-9 * scale);
  EXPECT_GT(ta.events.back(), 50u);
  EXPECT_EQ(ta.events.back(), tb.events.back());
}

TEST(PlantElementsValidation, BadKeysNameTheValueAndTheFix) {
  const auto msg = [](const PlantParameters& p) {
    try {
      Plant plant(p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  PlantParameters p = ModeDevice(80.0, 0.05, 1.2);
  EXPECT_EQ(msg(p),
            "mode_mass_ratio (handle mass / total mass) must be in (0, 1) with a structural mode "
            "(mode_f_hz = 80 Hz), got 1.2; e.g. 0.3 for a handle of 30 % of m");
  p = ModeDevice(0.0, 0.0, 0.3);
  EXPECT_EQ(msg(p),
            "mode_mass_ratio = 0.3 given without a structural mode; set mode_f_hz > 0 (the mode's "
            "frequency [Hz]) or omit it");
  p = ModeDevice(-5.0, 0.0, 0.3);
  EXPECT_EQ(msg(p),
            "mode_f_hz (structural mode frequency) must be non-negative and finite, got -5 Hz; use "
            "0 (or omit it) for a rigid device");
  p = ModeDevice(80.0, -0.1, 0.3);
  EXPECT_EQ(msg(p), "mode_zeta (structural mode damping ratio) must be non-negative and finite, got -0.1");
  p = PlantParameters{};
  p.elements.amp_bw_hz = -1.0;
  EXPECT_EQ(msg(p),
            "amp_bw_hz (amplifier bandwidth) must be non-negative and finite, got -1 Hz; use 0 (or "
            "omit it) for no amplifier lag");
  p = PlantParameters{};
  p.c_N = 0.11;
  p.elements.c_static_N = 0.05;
  EXPECT_EQ(msg(p),
            "c_static (breakaway friction) must be finite and >= the Coulomb friction c = 0.11 N, "
            "got 0.05 N; set c_static >= c or omit it (c_static = c)");
  p = PlantParameters{};
  p.elements.enc_jitter_counts = 0.3;
  EXPECT_EQ(msg(p),
            "enc_jitter_counts = 0.3 counts needs an encoder: set delta > 0 (the jitter is in "
            "counts of delta) or omit enc_jitter_counts");
  p.delta_m = 1e-5;
  p.elements.enc_jitter_counts = std::nan("");
  EXPECT_EQ(msg(p), "enc_jitter_counts (encoder noise sigma) must be non-negative and finite, got nan counts");
}

}  // namespace
}  // namespace hapticrig
