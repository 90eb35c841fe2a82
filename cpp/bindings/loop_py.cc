// Bindings for the real-time loop (cpp/include/hapticrig/loop/realtime_loop.h),
// its log writer (logging/log_writer.h) and safety options (safety/).
//
// One entry point, run_spring_damper(): opens the device by URI, asks an
// optional Python `before_run(description) -> dict` (the envelope check; it
// may raise to refuse), renders the paper's spring-damper (Eq. 15) on the
// paced loop with the GIL released, zeroes the force, shuts the device down,
// then closes the log with the run summary.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <ctime>
#include <memory>
#include <optional>
#include <string>

#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/device/device_factory.h"
#include "hapticrig/logging/log_writer.h"
#include "hapticrig/loop/pulse_excitation.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/transport/sim_device.h"
#include "json_cast.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

nlohmann::json DescribeDevice(Device& device) {
  const DeviceInfo i = device.Info();
  nlohmann::json d = {{"uri", i.uri},
                      {"kind", i.kind},
                      {"name", i.name},
                      {"serial", i.serial},
                      {"firmware_version", i.firmware_version},
                      {"counts_per_m", i.counts_per_m},
                      {"max_force_N", i.max_force_N},
                      {"period_s", i.period_s},
                      {"model", nullptr}};
  if (auto* sim = dynamic_cast<SimDevice*>(&device)) d["model"] = sim->model().ToJson();
  return d;
}

std::int64_t RealtimeNs() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000LL + ts.tv_nsec;
}

std::string UtcNow() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

nlohmann::json LoopOptionsJson(const LoopOptions& o) {
  const InstabilityOptions& i = o.safety.instability;
  return {{"rate_hz", o.rate_hz},
          {"duration_s", o.duration_s},
          {"clock", ToString(o.clock)},
          {"watchdog_s", o.watchdog_s},
          {"safety",
           {{"enabled", o.enable_safety},
            {"max_force_N", o.safety.max_force_N},
            {"velocity_limit_m_s", o.safety.velocity_limit_m_s},
            {"brake_damping_Ns_per_m", o.safety.brake_damping_Ns_per_m},
            {"velocity_cutoff_Hz", o.safety.velocity_cutoff_Hz},
            {"instability",
             {{"enabled", i.enabled},
              {"window_s", i.window_s},
              {"growth_ratio", i.growth_ratio},
              {"growing_windows", i.growing_windows},
              {"min_total_growth", i.min_total_growth},
              {"min_amplitude_N", i.min_amplitude_N},
              {"saturated_windows", i.saturated_windows}}}}},
          {"realtime",
           {{"fifo_priority", o.realtime.fifo_priority},
            {"lock_memory", o.realtime.lock_memory},
            {"cpu", o.realtime.cpu}}}};
}

struct DeviceCloser {
  Device* d;
  ~DeviceCloser() {
    try {
      if (d) d->Shutdown();
    } catch (...) {
    }
  }
};

py::dict RunSpringDamper(const std::string& device_uri, double K, double B, double f0, int n,
                         int k, std::optional<double> rate_hz, double duration_s,
                         const std::string& clock, std::optional<std::string> log_path,
                         py::object log_header, py::object before_run,
                         const std::string& calibration_dir, double watchdog_s,
                         double max_force_N, double velocity_limit_m_s,
                         double brake_damping_Ns_per_m, bool instability_detector,
                         double instability_window_s, double instability_growth_ratio,
                         int instability_growing_windows, double instability_min_total_growth,
                         double instability_min_amplitude_N, int fifo_priority, bool lock_memory,
                         int cpu, double flush_interval_s, double impulse_Ns) {
  DeviceOpenOptions open;
  open.calibration_dir = calibration_dir;
  std::unique_ptr<Device> device = OpenDevice(device_uri, open);
  DeviceCloser closer{device.get()};
  device->Configure();
  const nlohmann::json description = DescribeDevice(*device);
  const DeviceInfo info = device->Info();

  LoopOptions o;
  o.clock = ParseClockSource(clock);
  if (rate_hz) {
    o.rate_hz = *rate_hz;
  } else if (info.period_s > 0.0) {
    o.rate_hz = 1.0 / info.period_s;
  }
  if (info.kind == "sim" && info.period_s > 0.0 &&
      std::fabs(o.rate_hz * info.period_s - 1.0) > 1e-9) {
    ThrowInvalid("rate ", o.rate_hz, " Hz does not match the simulated device's period T = ",
                 info.period_s, " s (", 1.0 / info.period_s,
                 " Hz): the simulation advances one T per sample; set T in the URI, e.g. "
                 "sim://phantom?T=",
                 1.0 / o.rate_hz);
  }
  o.duration_s = duration_s;
  o.watchdog_s = watchdog_s;
  o.safety.max_force_N = max_force_N;
  o.safety.velocity_limit_m_s = velocity_limit_m_s;
  o.safety.brake_damping_Ns_per_m = brake_damping_Ns_per_m;
  o.safety.instability.enabled = instability_detector;
  o.safety.instability.window_s = instability_window_s;
  o.safety.instability.growth_ratio = instability_growth_ratio;
  o.safety.instability.growing_windows = instability_growing_windows;
  o.safety.instability.min_total_growth = instability_min_total_growth;
  o.safety.instability.min_amplitude_N = instability_min_amplitude_N;
  o.realtime.fifo_priority = fifo_priority;
  o.realtime.lock_memory = lock_memory;
  o.realtime.cpu = cpu;
  o.Validate();
  if (o.safety.max_force_N == 0.0) o.safety.max_force_N = info.max_force_N;

  SpringDamperParameters p;
  p.K_N_per_m = K;
  p.B_Ns_per_m = B;
  p.f0_Hz = f0;
  p.n = n;
  p.k = k;
  p.T_s = 1.0 / o.rate_hz;
  p.Validate();
  SpringDamperLaw law(p);
  // The impulse excitation: an open-loop pulse within the force limit before the law.
  const ForcePulse pulse = PulseForImpulse(impulse_Ns, p.T_s, o.safety.max_force_N);
  PulsedLaw pulsed(law, pulse);

  nlohmann::json header = nlohmann::json::object();
  if (!before_run.is_none()) {
    py::object extra = before_run(JsonToPy(description));
    if (!extra.is_none()) header = PyToJson(extra);
  }
  if (!log_header.is_none()) header.update(PyToJson(log_header));
  header["device"] = description;
  header["law"] = {{"name", "spring_damper"},
                   {"equation", "F = -[K + B H(z)^n D(z)] z^-k x_hat (paper Eq. 15)"},
                   {"K_N_per_m", K},
                   {"B_Ns_per_m", B},
                   {"f0_Hz", f0},
                   {"n", n},
                   {"k", k},
                   {"T_s", p.T_s}};
  header["excitation"] = {{"kind", pulse.ticks > 0 ? "force pulse" : "none"},
                          {"impulse_Ns", impulse_Ns},
                          {"pulse_force_N", pulse.force_N},
                          {"pulse_ticks", pulse.ticks}};
  header["loop"] = LoopOptionsJson(o);
  o.time_origin_ns = MonotonicNs();
  header["time_origin"] = {{"clock", "CLOCK_MONOTONIC"},
                           {"monotonic_ns", o.time_origin_ns},
                           {"utc", UtcNow()},
                           {"unix_ns", RealtimeNs()}};

  std::unique_ptr<LogWriter> log;
  if (log_path) {
    LogWriterOptions lo;
    lo.flush_interval_s = flush_interval_s;
    log = std::make_unique<LogWriter>(*log_path, header, lo);
  }

  LoopSummary summary;
  {
    RealtimeLoop loop(*device, pulsed, o, log.get());
    py::gil_scoped_release release;
    summary = loop.Run();  // ends with zero force commanded
    try {
      device->Deactivate();
    } catch (...) {
    }
    device->Shutdown();
  }
  nlohmann::json result = summary.ToJson();
  nlohmann::json writer = nullptr;
  if (log) {
    py::gil_scoped_release release;
    writer = log->Close(result).ToJson();
  }
  result["log"] = writer;
  result["log_path"] = log_path ? nlohmann::json(*log_path) : nlohmann::json(nullptr);
  result["device"] = description;
  result["excitation"] = header["excitation"];
  result["report"] = summary.Report();
  return JsonToPy(result);
}

void InitLoop(py::module_& m) {
  m.def("run_spring_damper", &RunSpringDamper, py::arg("device"), py::arg("K"), py::arg("B"),
        py::arg("f0"), py::arg("n"), py::kw_only(), py::arg("k") = 0,
        py::arg("rate_hz") = py::none(), py::arg("duration_s") = 10.0,
        py::arg("clock") = "host", py::arg("log_path") = py::none(),
        py::arg("log_header") = py::none(), py::arg("before_run") = py::none(),
        py::arg("calibration_dir") = "", py::arg("watchdog_s") = 0.1,
        py::arg("max_force_N") = 0.0, py::arg("velocity_limit_m_s") = 1.0,
        py::arg("brake_damping_Ns_per_m") = 5.0, py::arg("instability_detector") = true,
        py::arg("instability_window_s") = 0.1, py::arg("instability_growth_ratio") = 1.02,
        py::arg("instability_growing_windows") = 5,
        py::arg("instability_min_total_growth") = 1.25,
        py::arg("instability_min_amplitude_N") = 0.2, py::arg("fifo_priority") = 0,
        py::arg("lock_memory") = false, py::arg("cpu") = -1, py::arg("flush_interval_s") = 0.01,
        py::arg("impulse_Ns") = 0.0,
        R"doc(
Render the spring-damper F = -[K + B H(z)^n D(z)] z^-k x_hat (paper Eq. 15) on
the device at `device` (URI) with the paced real-time loop, logging every tick.

K [N/m], B [Ns/m], f0 [Hz], n filters, k samples of software delay;
rate_hz [Hz] (default: the device's report rate), duration_s [s],
clock 'host' | 'device' | 'lockstep'. before_run(description: dict) is called
with the opened device's description before the first tick; it may raise to
refuse the run, and the dict it returns is merged into the log header (as is
log_header). Safety: max_force_N (0: the device's limit), velocity_limit_m_s
(0: no brake), brake_damping_Ns_per_m, instability_* (see safety_monitor.h).
Real time: fifo_priority (0: off), lock_memory, cpu (-1: no pinning).
impulse_Ns [N s]: an open-loop force pulse before the law takes over, F_p =
impulse / (M T) over the first M = ceil(impulse / (F_max T)) samples, F_max the
safety force limit (loop/pulse_excitation.h); "excitation" in the result and
the log header states F_p and M.

Returns the run summary as a dict: reason, message, ticks, overruns,
statistics, ..., "report" (text), "log" (writer counters), "device".
The GIL is released while the loop runs; SIGINT/SIGTERM end it cleanly.)doc");
  m.def(
      "read_log_header", [](const std::string& path) { return JsonToPy(ReadLogHeader(path)); },
      py::arg("path"), "The JSON header of a hapticrig log file (C++ reader).");
}

const Registrar kReg(60, "loop", &InitLoop);

}  // namespace
}  // namespace hapticrig::bindings
