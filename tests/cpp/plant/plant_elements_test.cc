// Physics checks of the opt-in plant elements (cpp/src/plant/plant.cc):
// structural mode, amplifier lag, stiction, encoder jitter; and that with all
// of them absent the plant is bit-for-bit the rigid plant it was before them.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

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

}  // namespace
}  // namespace hapticrig
