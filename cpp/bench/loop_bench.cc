// Real-time loop benchmarks (Google Benchmark). Prints:
//  - the tick compute time of the spring-damper, n = 4, on the simulated
//    Phantom with the safety interlocks and logging on (target < 2 µs), and
//    its parts (the law alone; the loop's own work on a device that does nothing);
//  - the period / jitter / wake-up statistics of a 10 s, 1 kHz host-clocked
//    run on this machine, at normal priority and with SCHED_FIFO 80 + mlockall
//    (falls back, with a warning, where not permitted);
//  - one validation trial on the simulator (3000 ticks, lockstep clock, safety
//    monitor on, every record kept in memory, no log file), per tick, against
//    the bare read -> law -> write of LoopCore on the same device: the
//    overhead the loop's bookkeeping adds to a simulated experiment, with the
//    host clock read per tick and in virtual time (what an experiment's trial uses).
// Run: build/NAME/cpp/loop_bench  (or --benchmark_filter=Tick for the fast part)
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstdio>
#include <string>

#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/logging/log_writer.h"
#include "hapticrig/loop/loop_parts.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/safety/safety_monitor.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

DeviceModel Phantom() {
  DeviceModel m;  // calibration/phantom/model.json
  m.m_kg = 0.094;
  m.b_Ns_per_m = 0.10;
  m.c_N = 0.11;
  m.delta_m = 5.25e-05;
  m.T_s = 0.001;
  m.name = "phantom";
  return m;
}

SpringDamperParameters LawN4() {
  SpringDamperParameters p;
  p.K_N_per_m = 300.0;
  p.B_Ns_per_m = 0.5;
  p.f0_Hz = 100.0;
  p.n = 4;
  p.T_s = 0.001;
  return p;
}

std::string TempLog(const char* name) {
  return "/tmp/hapticrig_loop_bench_" + std::string(name) + "_" + std::to_string(getpid()) +
         ".hrlog";
}

// A device whose Read/Write cost nothing: isolates the loop's own work.
class NullDevice final : public Device {
 public:
  DeviceInfo Info() const override { return DeviceInfo{}; }

 protected:
  void DoConfigure() override {}
  IoStatus DoRead(DeviceSample* out) noexcept override {
    out->position_m = 1e-4 * static_cast<double>((++seq_ & 15u));
    out->sequence = seq_;
    return IoStatus::kOk;
  }
  IoStatus DoWrite(double) noexcept override { return IoStatus::kOk; }

 private:
  std::uint32_t seq_ = 0;
};

// What the real-time loop does per tick, minus the sleep: read -> law ->
// safety -> write, then its bookkeeping parts (loop/loop_parts.h: sequence
// tracking, echo latency, the log record) and the push to the log.
void TickWithLogging(benchmark::State& state, Device& dev) {
  SpringDamperLaw law(LawN4());
  SafetyOptions so;
  so.period_s = 0.001;
  SafetyMonitor safety(so);
  LoopCore core(dev, law, &safety);
  core.set_timestamps(true);
  dev.Configure();
  dev.Activate();
  const std::string path = TempLog("tick");
  // Unpaced, the producer runs ~1000x faster than a 1 kHz loop: a large ring
  // and a 1 ms writer period keep the ring from overflowing (counted below).
  LogWriterOptions lo;
  lo.ring_capacity_records = 1u << 20;
  lo.flush_interval_s = 0.001;
  LogWriter log(path, nlohmann::json::object(), lo);
  SequenceTracker sequence(SequenceTracker::MaxStepFor(0.1, 1000.0));
  EchoLatency latency;
  LoopStatistics stats(1000000);
  TickRecord tr;
  for (auto _ : state) {
    const std::int64_t start = MonotonicNs();
    core.Tick(&tr);
    const SequenceTracker::Step step = sequence.Observe(tr.sample.sequence);
    latency.OnSample(tr.sample.echoed_sequence, tr.read_done_ns, &stats);
    latency.OnWrite(tr.write_done_ns);
    log.Push(MakeLogRecord(tr, start, step.index, TickFlags(tr), tr.write_done_ns - start));
    benchmark::DoNotOptimize(tr);
  }
  const LogWriterSummary s = log.Close({});
  state.counters["ring_dropped"] = static_cast<double>(s.ring_dropped);
  std::remove(path.c_str());
}

void BM_Tick_SimPhantom_SpringDamperN4_SafetyAndLogging(benchmark::State& state) {
  SimDevice dev(Phantom());
  TickWithLogging(state, dev);
}
BENCHMARK(BM_Tick_SimPhantom_SpringDamperN4_SafetyAndLogging);

void BM_Tick_NullDevice_SpringDamperN4_SafetyAndLogging(benchmark::State& state) {
  NullDevice dev;
  TickWithLogging(state, dev);
}
BENCHMARK(BM_Tick_NullDevice_SpringDamperN4_SafetyAndLogging);

void BM_Law_SpringDamperN4(benchmark::State& state) {
  SpringDamperLaw law(LawN4());
  double x = 0.0;
  for (auto _ : state) {
    x = x > 1e-3 ? 0.0 : x + 5.25e-5;
    benchmark::DoNotOptimize(law.Update(x));
  }
}
BENCHMARK(BM_Law_SpringDamperN4);

// A validation trial: the lockstep RealtimeLoop over 3000 ticks with the
// safety monitor, keeping whole records or only the record columns.
enum class TrialKeeps { kRecords, kColumns };

void Trial3000Lockstep(benchmark::State& state, bool lockstep_timing, TrialKeeps keeps) {
  std::vector<LogRecord> records;
  for (auto _ : state) {
    SimDeviceOptions so;
    so.x0_m = 0.002;
    SimDevice dev(Phantom(), so);
    SpringDamperLaw law(LawN4());
    LoopOptions o;
    o.rate_hz = 1000.0;
    o.duration_s = 3.0;
    o.clock = ClockSource::kLockstep;
    o.lockstep_timing = lockstep_timing;
    RealtimeLoop loop(dev, law, o, nullptr);
    if (keeps == TrialKeeps::kRecords) {
      records.clear();
      records.reserve(3000 + 16);
      loop.set_record_buffer(&records);
      benchmark::DoNotOptimize(loop.Run());
      benchmark::DoNotOptimize(records.data());
    } else {
      RecordColumns columns(3000 + 16);
      loop.set_record_columns(&columns);
      benchmark::DoNotOptimize(loop.Run());
      benchmark::DoNotOptimize(columns.x_hat_m());
    }
  }
  state.counters["ns_per_tick"] =
      benchmark::Counter(3000.0 * state.iterations(),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
// What run_law did for an experiment on sim:// before virtual time: host clock, records.
void BM_Trial3000_Lockstep_RealtimeLoop(benchmark::State& state) {
  Trial3000Lockstep(state, true, TrialKeeps::kRecords);
}
BENCHMARK(BM_Trial3000_Lockstep_RealtimeLoop)->Unit(benchmark::kMicrosecond);

// LoopOptions::lockstep_timing = false: virtual time, no host clock read, compute
// statistics or record checksum per tick.
void BM_Trial3000_Lockstep_VirtualTime(benchmark::State& state) {
  Trial3000Lockstep(state, false, TrialKeeps::kRecords);
}
BENCHMARK(BM_Trial3000_Lockstep_VirtualTime)->Unit(benchmark::kMicrosecond);

// The trial as an experiment runs it now: virtual time and the record columns
// (tick, x_hat, force, flags) in place of whole records.
void BM_Trial3000_Lockstep_VirtualTimeColumns(benchmark::State& state) {
  Trial3000Lockstep(state, false, TrialKeeps::kColumns);
}
BENCHMARK(BM_Trial3000_Lockstep_VirtualTimeColumns)->Unit(benchmark::kMicrosecond);

// The same 3000 ticks as bare LoopCore ticks (no safety, no records): the floor.
void BM_Trial3000_LoopCoreOnly(benchmark::State& state) {
  for (auto _ : state) {
    SimDeviceOptions so;
    so.x0_m = 0.002;
    SimDevice dev(Phantom(), so);
    SpringDamperLaw law(LawN4());
    dev.Configure();
    dev.Activate();
    LoopCore core(dev, law);
    TickRecord tr;
    for (int i = 0; i < 3000; ++i) core.Tick(&tr);
    benchmark::DoNotOptimize(tr);
  }
  state.counters["ns_per_tick"] =
      benchmark::Counter(3000.0 * state.iterations(),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_Trial3000_LoopCoreOnly)->Unit(benchmark::kMicrosecond);

// 10 s at 1 kHz on absolute deadlines, the simulated Phantom, n = 4, logging on.
void Jitter10s(benchmark::State& state, int fifo_priority) {
  for (auto _ : state) {
    SimDeviceOptions so;
    so.x0_m = 0.002;
    SimDevice dev(Phantom(), so);
    SpringDamperLaw law(LawN4());
    LoopOptions o;
    o.rate_hz = 1000.0;
    o.duration_s = 10.0;
    o.realtime.fifo_priority = fifo_priority;
    o.realtime.lock_memory = fifo_priority > 0;
    const std::string path = TempLog("jitter");
    LogWriter log(path, nlohmann::json::object());
    RealtimeLoop loop(dev, law, o, &log);
    const LoopSummary s = loop.Run();
    log.Close(s.ToJson());
    std::remove(path.c_str());
    std::printf("\n--- 10 s, 1 kHz, host clock, %s ---\n%s",
                fifo_priority > 0 ? "SCHED_FIFO 80 + mlockall" : "normal priority",
                s.Report().c_str());
    for (const std::string& w : s.warnings) std::printf("  warning: %s\n", w.c_str());
    const Histogram& j = s.statistics.jitter();
    state.counters["jitter_p50_us"] = j.Percentile(0.5) * 1e-3;
    state.counters["jitter_p99_us"] = j.Percentile(0.99) * 1e-3;
    state.counters["jitter_p999_us"] = j.Percentile(0.999) * 1e-3;
    state.counters["jitter_max_us"] = j.max_ns() * 1e-3;
    state.counters["overruns"] = static_cast<double>(s.overruns);
    state.counters["ticks"] = static_cast<double>(s.ticks);
  }
}
void BM_Jitter10s_1kHz_NormalPriority(benchmark::State& state) { Jitter10s(state, 0); }
void BM_Jitter10s_1kHz_Fifo80(benchmark::State& state) { Jitter10s(state, 80); }
BENCHMARK(BM_Jitter10s_1kHz_NormalPriority)->Iterations(1)->Unit(benchmark::kSecond);
BENCHMARK(BM_Jitter10s_1kHz_Fifo80)->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace
}  // namespace hapticrig

BENCHMARK_MAIN();
