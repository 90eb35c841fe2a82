// Time of one identification fit (FitRecord) of a 10 s, 1 kHz chirp record of
// the simulated Phantom (Δ = 52.5 µm unless stated), by objective, substeps
// and encoder step. Accuracy against time is printed by
// tests/bench/bench_identify.py; this measures the C++ alone.
#include <benchmark/benchmark.h>

#include <map>

#include "hapticrig/model/device_model.h"
#include "hapticrig/excitation/excitation.h"
#include "hapticrig/sysid/fit.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig::sysid {
namespace {

const IdentificationRecord& Record(double delta_m) {
  static std::map<double, IdentificationRecord> cache;
  auto it = cache.find(delta_m);
  if (it != cache.end()) return it->second;
  DeviceModel model;
  model.name = "phantom";
  model.m_kg = 0.094;
  model.b_Ns_per_m = 0.10;
  model.c_N = 0.11;
  model.delta_m = delta_m;
  model.T_s = 0.001;
  SimDevice device(model);
  ExcitationOptions eo;
  eo.force_noise_N = 0.005;
  return cache[delta_m] = RunExcitation(device, eo).records.at(0);
}

void BM_Fit(benchmark::State& state, Objective objective, double delta_m, bool covariance) {
  const IdentificationRecord& r = Record(delta_m);
  FitOptions o;
  o.objective = objective;
  o.substeps = static_cast<int>(state.range(0));
  o.compute_covariance = covariance;
  for (auto _ : state) {
    const FitResult f = FitRecord(r, o);
    benchmark::DoNotOptimize(f.estimate.m_kg);
  }
}

BENCHMARK_CAPTURE(BM_Fit, l2_fine, Objective::kL2, 5.25e-5, false)
    ->Arg(1)->Arg(2)->Arg(4)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Fit, l2_fine_covariance, Objective::kL2, 5.25e-5, true)
    ->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Fit, l1_fine_covariance, Objective::kL1, 5.25e-5, true)
    ->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Fit, l2_coarse_covariance, Objective::kL2, 1.5e-3, true)
    ->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Fit, l1_coarse_covariance, Objective::kL1, 1.5e-3, true)
    ->Arg(2)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace hapticrig::sysid

BENCHMARK_MAIN();
