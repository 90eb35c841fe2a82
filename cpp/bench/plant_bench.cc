// Cost per simulated second of the sampled plant in lockstep with the
// spring-damper law (cpp/src/plant, cpp/src/loop/lockstep.cc), for scenes of
// increasing content, and the speed/accuracy trade of the event knobs.
//
//   build/NAME/cpp/plant_bench [--benchmark_filter=...]
//
// Counters: x_realtime = simulated seconds per wall-clock second (one core);
// events/s = friction events per simulated second; max_err_m = largest
// |x - x_ref| against a tight reference (bracketed, 32 substeps, 1e-15 s).
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/loop/lockstep.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

DeviceModel Phantom(double c, double delta, double td) {
  DeviceModel m;
  m.m_kg = 0.094;
  m.b_Ns_per_m = 0.1;
  m.c_N = c;
  m.delta_m = delta;
  m.T_s = 1e-3;
  m.td_s = td;
  m.name = "phantom";
  return m;
}

SpringDamperParameters Law(double K, double B, int n) {
  SpringDamperParameters p;
  p.K_N_per_m = K;
  p.B_Ns_per_m = B;
  p.f0_Hz = 30;
  p.n = n;
  p.T_s = 1e-3;
  return p;
}

// Runs `seconds` of simulated time per iteration.
void RunScene(benchmark::State& state, const DeviceModel& model, const SimDeviceOptions& options,
              const SpringDamperParameters& law_params, double seconds) {
  SimDevice dev(model, options);
  dev.Configure();
  dev.Activate();
  SpringDamperLaw law(law_params);
  LockstepRecord rec;
  LockstepOptions o;
  o.num_ticks = static_cast<std::uint64_t>(std::llround(seconds / model.T_s));
  std::uint64_t events = 0;
  for (auto _ : state) {
    dev.ResetState();
    law.Reset();
    const auto s = RunLockstep(dev, law, o, &rec);
    if (!s.ok) state.SkipWithError(s.message.c_str());
    events += dev.plant().friction_events();
    benchmark::DoNotOptimize(rec.x_m.data());
  }
  const double sim_s = seconds * static_cast<double>(state.iterations());
  state.counters["x_realtime"] = benchmark::Counter(sim_s, benchmark::Counter::kIsRate);
  state.counters["events/s"] = static_cast<double>(events) / sim_s;
}

// (a) Pure spring, uncoupled, no friction, ideal sensor, no delay.
void BM_PureSpringUncoupled(benchmark::State& state) {
  SimDeviceOptions o;
  o.v0_m_s = 0.1;
  RunScene(state, Phantom(0, 0, 0), o, Law(200, 0, 0), 1.0);
}
BENCHMARK(BM_PureSpringUncoupled)->Unit(benchmark::kMicrosecond);

// (b) Full model (friction, Δ = 52.5 µm, t_d = 5 ms, n = 4 filter) sliding:
// a steady 1 N push against the virtual damper keeps the mass moving one way.
void BM_FullModelSliding(benchmark::State& state) {
  SimDeviceOptions o;
  o.human.force_N = 1.0;
  RunScene(state, Phantom(0.11, 52.5e-6, 0.005), o, Law(0, 0.5, 4), 1.0);
}
BENCHMARK(BM_FullModelSliding)->Unit(benchmark::kMicrosecond);

// (c) Full model stuck: spring + press within the friction band, never moves.
void BM_FullModelStuck(benchmark::State& state) {
  SimDeviceOptions o;
  o.human.force_N = 0.05;
  RunScene(state, Phantom(0.11, 52.5e-6, 0.005), o, Law(200, 0.5, 4), 1.0);
}
BENCHMARK(BM_FullModelStuck)->Unit(benchmark::kMicrosecond);

// (d) Worst case: a 500 Hz back-and-forth press (±0.3 N > c, reversing every
// sample) makes the mass stop and reverse inside every sample: two friction
// events per sample, with the full model and the n = 4 law.
void BM_FullModelStickSlipEverySample(benchmark::State& state) {
  SimDeviceOptions o;
  for (int i = 0; i < 1000; ++i) o.human.force_schedule_N.push_back(i % 2 ? -0.3 : 0.3);
  RunScene(state, Phantom(0.11, 52.5e-6, 0.005), o, Law(30, 0.2, 4), 1.0);
}
BENCHMARK(BM_FullModelStickSlipEverySample)->Unit(benchmark::kMicrosecond);

// (d') The same with a hand impedance (m_h, b_h, k_h): events are bracketed
// on substeps and located by the Illinois method.
void BM_CoupledStickSlipEverySample(benchmark::State& state) {
  SimDeviceOptions o;
  o.human.m_h_kg = 0.05;
  o.human.b_h_Ns_per_m = 1.0;
  o.human.k_h_N_per_m = 100.0;
  for (int i = 0; i < 1000; ++i) o.human.force_schedule_N.push_back(i % 2 ? -0.3 : 0.3);
  RunScene(state, Phantom(0.11, 52.5e-6, 0.005), o, Law(30, 0.2, 4), 1.0);
}
BENCHMARK(BM_CoupledStickSlipEverySample)->Unit(benchmark::kMicrosecond);

// Speed/accuracy of event_substeps and event_tolerance_s on a coupled
// stick-slip scene: a stiff hand (k_h = 2000 N/m) pressing with a 0.5 Hz
// ±0.6 N sweep plus a 10 Hz ±0.4 N square wave against friction and a
// spring-damper (2 s per iteration).
std::vector<double> CoupledTrace(int substeps, double tol, std::uint64_t* events) {
  SimDeviceOptions o;
  o.human.m_h_kg = 0.02;
  o.human.b_h_Ns_per_m = 0.05;
  o.human.k_h_N_per_m = 2000.0;
  for (int i = 0; i < 2000; ++i) {
    const double square = (i / 50) % 2 ? 0.4 : -0.4;  // 10 Hz ±0.4 N on a 0.5 Hz sweep
    o.human.force_schedule_N.push_back(0.6 * std::sin(2 * M_PI * 0.5e-3 * i) + square);
  }
  o.plant.event_substeps = substeps;
  o.plant.event_tolerance_s = tol;
  o.v0_m_s = 0.05;
  SimDevice dev(Phantom(0.11, 0, 0), o);
  dev.Configure();
  dev.Activate();
  SpringDamperLaw law(Law(300, 0.5, 1));
  LockstepRecord rec;
  LockstepOptions lo;
  lo.num_ticks = 2000;
  RunLockstep(dev, law, lo, &rec);
  *events = dev.plant().friction_events();
  return rec.x_m;
}

void BM_EventKnobs(benchmark::State& state) {
  const int substeps = static_cast<int>(state.range(0));
  const double tol = state.range(1) == 0 ? 0.0 : std::pow(10.0, -static_cast<double>(state.range(1)));
  std::uint64_t ev = 0;
  const auto ref = CoupledTrace(32, 1e-15, &ev);  // tight bracketed reference
  std::vector<double> x;
  for (auto _ : state) {
    x = CoupledTrace(substeps, tol, &ev);
    benchmark::DoNotOptimize(x.data());
  }
  double err = 0.0;
  for (std::size_t i = 0; i < x.size(); ++i) err = std::max(err, std::abs(x[i] - ref[i]));
  state.counters["x_realtime"] =
      benchmark::Counter(2.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["max_err_m"] = err;
  state.counters["events/s"] = static_cast<double>(ev) / 2.0;
}
// Args: {event_substeps, -log10(event_tolerance_s)}; tolerance index 0 is the
// closed-form default (event_tolerance_s = 0, substeps unused).
BENCHMARK(BM_EventKnobs)
    ->Args({1, 0})
    ->Args({1, 6})->Args({2, 6})->Args({8, 6})
    ->Args({2, 4})->Args({2, 9})->Args({2, 12})
    ->Unit(benchmark::kMicrosecond);

// ---------------------------------------------------------------------------
// Cost of each plant element (issue 14), on the scenes above: (a) the pure
// spring (linear) and (b) the full model sliding (friction events), each
// with one element added; BM_PureSpringUncoupled and BM_FullModelSliding are
// the rigid baselines. "general path" = the full-linear-state integrator
// that a mode or an amplifier lag switches on.

DeviceModel WithElements(DeviceModel m, double mode_f_hz, double amp_bw_hz, double c_static,
                         double jitter) {
  m.elements.mode_f_hz = mode_f_hz;
  if (mode_f_hz > 0) {
    m.elements.mode_zeta = 0.05;
    m.elements.mode_mass_ratio = 0.3;
  }
  m.elements.amp_bw_hz = amp_bw_hz;
  if (c_static > 0) m.elements.c_static_N = c_static;
  m.elements.enc_jitter_counts = jitter;
  return m;
}

// Linear scene (no friction): the general path's cost is one 5-state map per sample.
void BM_ElementPureSpring(benchmark::State& state) {
  SimDeviceOptions o;
  o.v0_m_s = 0.1;
  const int which = static_cast<int>(state.range(0));
  const DeviceModel base = Phantom(0, which == 3 ? 52.5e-6 : 0, 0);
  const DeviceModel m = which == 0   ? WithElements(base, 80, 0, 0, 0)    // mode
                        : which == 1 ? WithElements(base, 0, 150, 0, 0)   // amplifier lag
                        : which == 2 ? WithElements(base, 80, 150, 0, 0)  // both
                                     : WithElements(base, 0, 0, 0, 0.3);  // jitter (rigid path)
  state.SetLabel(which == 0 ? "mode 80 Hz" : which == 1 ? "amp 150 Hz" : which == 2 ? "mode+amp" : "jitter 0.3");
  RunScene(state, m, o, Law(200, 0, 0), 1.0);
}
BENCHMARK(BM_ElementPureSpring)->DenseRange(0, 3)->Unit(benchmark::kMicrosecond);

// Full model sliding (friction, Δ, t_d = 5 ms, n = 4) with one element each.
void BM_ElementFullModelSliding(benchmark::State& state) {
  SimDeviceOptions o;
  o.human.force_N = 1.0;
  const int which = static_cast<int>(state.range(0));
  const DeviceModel base = Phantom(0.11, 52.5e-6, 0.005);
  DeviceModel m = base;
  switch (which) {
    case 0: m = WithElements(base, 80, 0, 0, 0); state.SetLabel("mode 80 Hz"); break;
    case 1: m = WithElements(base, 0, 150, 0, 0); state.SetLabel("amp 150 Hz"); break;
    case 2: m = WithElements(base, 0, 0, 0.2, 0); state.SetLabel("stiction 0.2 N (rigid path)"); break;
    case 3: m = WithElements(base, 0, 0, 0, 0.3); state.SetLabel("jitter 0.3 (rigid path)"); break;
    default: o.plant.general_path = true; state.SetLabel("no element, general path"); break;
  }
  RunScene(state, m, o, Law(0, 0.5, 4), 1.0);
}
BENCHMARK(BM_ElementFullModelSliding)->DenseRange(0, 4)->Unit(benchmark::kMicrosecond);

// Events: the ±0.3 N 500 Hz stick-slip press of (d) with stiction (rigid
// path), and with a mode, where the handle filters a 500 Hz press, so the
// press is a ±0.6 N 50 Hz square wave on the handle instead (the motor side
// sticks, breaks away and stops again while the handle rings).
void BM_ElementStickSlipEverySample(benchmark::State& state) {
  SimDeviceOptions o;
  const int which = static_cast<int>(state.range(0));
  for (int i = 0; i < 1000; ++i) {
    o.human.force_schedule_N.push_back(which == 0 ? ((i / 10) % 2 ? -0.6 : 0.6) : (i % 2 ? -0.3 : 0.3));
  }
  const DeviceModel base = Phantom(0.11, 52.5e-6, 0.005);
  const DeviceModel m = which == 0 ? WithElements(base, 80, 0, 0, 0) : WithElements(base, 0, 0, 0.2, 0);
  state.SetLabel(which == 0 ? "mode 80 Hz" : "stiction 0.2 N (rigid path)");
  RunScene(state, m, o, Law(30, 0.2, 4), 1.0);
}
BENCHMARK(BM_ElementStickSlipEverySample)->DenseRange(0, 1)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace hapticrig

BENCHMARK_MAIN();
