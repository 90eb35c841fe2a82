// Bindings for the real-time loop (cpp/include/hapticrig/loop/realtime_loop.h),
// its options (loop, safety/, real time), the force-pulse excitation
// (loop/pulse_excitation.h) and the log writer (logging/log_writer.h).
//
// One entry point, run_law(): opens the device (a URI, or a Device object),
// asks an optional Python `before_run(description) -> dict` (it may raise to
// refuse), has the loop read and check the gains envelope of
// LoopOptions.gains (GainGuard: GainsRefused before any force), runs any ControlLaw (C++ or a Python
// subclass) on the RealtimeLoop with the GIL released, zeroes the force,
// shuts the device down, then closes the log with the run summary. The
// device's natural clock is lockstep for the simulator and the host clock
// for a rig; every run has the same safety monitor and log format.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <ctime>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include "control_law_trampoline.h"
#include "hapticrig/common/check.h"
#include "hapticrig/control/lti_law.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/control/virtual_wall.h"
#include "hapticrig/device/device_factory.h"
#include "hapticrig/logging/log_writer.h"
#include "hapticrig/loop/pulse_excitation.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/safety/gain_guard.h"
#include "hapticrig/safety/gains_envelope.h"
#include "json_cast.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

// LoopOptions as Python sees it: rate and clock may be left to the device.
struct PyLoopOptions {
  LoopOptions loop;
  std::optional<double> rate_hz;       // None: the device's report rate
  std::optional<std::string> clock;    // None: lockstep on sim, host on a rig
  double flush_interval_s = 0.01;      // log writer period [s]
  // The gains envelope the loop enforces (GainGuard) and the gain schedule.
  std::optional<std::string> gains;    // gains.json path; None: no envelope
  bool unsafe = false;
  py::object model = py::none();       // None, a model file path or a DeviceModel
  nlohmann::json gain_schedule;        // null, a list of steps or {"steps": [...]}
};

// The envelope options of `p` as the loop takes them (the schedule parsed
// from the law's gains `start`).
GainGuardOptions GuardOptions(const PyLoopOptions& p, const SpringDamperGains& start) {
  GainGuardOptions g;
  g.envelope_path = p.gains.value_or("");
  g.unsafe = p.unsafe;
  g.print_warnings = false;  // hapticrig run prints the Python reader's friendlier warning
  if (py::isinstance<DeviceModel>(p.model)) {
    g.model = p.model.cast<DeviceModel>();
  } else if (!p.model.is_none()) {
    g.model_file = py::str(py::module_::import("os").attr("fspath")(p.model));
  }
  if (!p.gain_schedule.is_null()) g.schedule = ParseGainSchedule(p.gain_schedule, "gain_schedule", start);
  return g;
}

nlohmann::json GainsOptionsJson(const PyLoopOptions& p) {
  return {{"gains", p.gains ? nlohmann::json(*p.gains) : nlohmann::json()},
          {"unsafe", p.unsafe},
          {"gain_schedule", p.gain_schedule}};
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

nlohmann::json InstabilityJson(const InstabilityOptions& i) {
  return {{"enabled", i.enabled},
          {"window_s", i.window_s},
          {"growth_ratio", i.growth_ratio},
          {"growing_windows", i.growing_windows},
          {"min_total_growth", i.min_total_growth},
          {"min_amplitude_N", i.min_amplitude_N},
          {"saturated_windows", i.saturated_windows}};
}

nlohmann::json SafetyJson(const SafetyOptions& s, bool enabled) {
  return {{"enabled", enabled},
          {"max_force_N", s.max_force_N},
          {"velocity_limit_m_s", s.velocity_limit_m_s},
          {"brake_damping_Ns_per_m", s.brake_damping_Ns_per_m},
          {"velocity_cutoff_Hz", s.velocity_cutoff_Hz},
          {"max_plausible_speed_m_s", s.max_plausible_speed_m_s},
          {"instability", InstabilityJson(s.instability)}};
}

nlohmann::json RealtimeJson(const RealtimeOptions& r) {
  return {{"fifo_priority", r.fifo_priority}, {"lock_memory", r.lock_memory}, {"cpu", r.cpu}};
}

nlohmann::json LoopOptionsJson(const LoopOptions& o) {
  nlohmann::json j = {{"rate_hz", o.rate_hz},
          {"duration_s", o.duration_s},
          {"clock", ToString(o.clock)},
          {"watchdog_s", o.watchdog_s},
          {"max_consecutive_protocol_errors", o.max_consecutive_protocol_errors},
          {"safety", SafetyJson(o.safety, o.enable_safety)},
          {"realtime", RealtimeJson(o.realtime)}};
  if (!o.lockstep_timing) j["lockstep_timing"] = false;  // default runs: the header as before
  return j;
}

nlohmann::json PyLoopOptionsJson(const PyLoopOptions& p) {
  nlohmann::json j = LoopOptionsJson(p.loop);
  j["rate_hz"] = p.rate_hz ? nlohmann::json(*p.rate_hz) : nlohmann::json(nullptr);
  j["clock"] = p.clock ? nlohmann::json(*p.clock) : nlohmann::json(nullptr);
  j["flush_interval_s"] = p.flush_interval_s;
  j.update(GainsOptionsJson(p));
  return j;
}

nlohmann::json SpringDamperJson(const SpringDamperParameters& p) {
  return {{"K_N_per_m", p.K_N_per_m}, {"B_Ns_per_m", p.B_Ns_per_m}, {"f0_Hz", p.f0_Hz},
          {"n", p.n},                 {"k", p.k},                   {"T_s", p.T_s}};
}

// What the log header says about the law; the law's own period T [s] (0: it has none).
nlohmann::json DescribeLaw(const ControlLaw& law, double* law_period_s) {
  *law_period_s = 0.0;
  if (auto* sd = dynamic_cast<const SpringDamperLaw*>(&law)) {
    *law_period_s = sd->parameters().T_s;
    nlohmann::json j = SpringDamperJson(sd->parameters());
    j["name"] = "spring_damper";
    j["equation"] = "F = -[K + B H(z)^n D(z)] z^-k x_hat (paper Eq. 15)";
    return j;
  }
  if (auto* w = dynamic_cast<const VirtualWall*>(&law)) {
    const VirtualWallParameters& p = w->parameters();
    *law_period_s = p.contact.T_s;
    nlohmann::json j = SpringDamperJson(p.contact);
    j["name"] = "wall";
    j["equation"] =
        "F = -[K + B H(z)^n D(z)] z^-k (x_hat - x_w) on penetration only, never pulling";
    j["wall_position_m"] = p.wall_position_m;
    j["direction"] = p.direction;
    return j;
  }
  if (auto* lti = dynamic_cast<const LtiLaw*>(&law)) {
    nlohmann::json sections = nlohmann::json::array();
    for (const LtiLaw::Section& s : lti->sections()) {
      sections.push_back({{"num", s.num}, {"den", s.den}});
    }
    return {{"name", "lti"},
            {"equation", "F = -Q(z) x_hat, Q = prod_i num_i(z^-1)/den_i(z^-1) [N/m]"},
            {"sections", sections}};
  }
  if (dynamic_cast<const PyControlLaw*>(&law) != nullptr) {
    py::gil_scoped_acquire gil;
    py::object self = py::cast(&law, py::return_value_policy::reference);
    const std::string type = py::str(py::type::handle_of(self).attr("__qualname__"));
    const std::string module = py::str(py::type::handle_of(self).attr("__module__"));
    return {{"name", "python"}, {"class", module + "." + type}};
  }
  return {{"name", "custom"}};
}

// A Python law on a paced clock must keep time: its update is timed (200
// calls, GIL held) and refused when the 99th percentile exceeds a quarter of
// the period, which leaves the loop the rest for I/O and the GIL hand-over.
void CheckPythonLawKeepsTime(PyControlLaw& law, const LoopOptions& o) {
  constexpr int kCalls = 200;
  std::vector<std::int64_t> ns(kCalls);
  law.clear_error();
  for (int i = 0; i < kCalls; ++i) {
    const std::int64_t t0 = MonotonicNs();
    const double f = law.Update(0.0);
    ns[i] = MonotonicNs() - t0;
    if (!std::isfinite(f)) {
      law.Reset();
      ThrowInvalid("the Python law's update(0.0) returned ", f,
                   law.last_error().empty() ? "" : " (it raised: " + law.last_error() + ")",
                   "; it must return a finite force [N]");
    }
  }
  law.Reset();
  std::sort(ns.begin(), ns.end());
  const double p99_s = ns[kCalls * 99 / 100] * 1e-9;
  const double period_s = 1.0 / o.rate_hz;
  if (p99_s > 0.25 * period_s) {
    ThrowInvalid("the Python law cannot keep time on the ", ToString(o.clock), " clock: update() takes ",
                 p99_s * 1e6, " us (99th percentile of ", kCalls, " calls) against a period of ",
                 period_s * 1e6, " us at ", o.rate_hz,
                 " Hz (at most a quarter of it is allowed); lower rate_hz, write the law in C++ "
                 "(SpringDamperLaw, VirtualWall, LtiLaw), or run it on sim:// (lockstep clock)");
  }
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

py::object MakeRecordDtype() {
  py::list names, formats, offsets;
  for (const auto& f : LogRecordSchema()) {
    names.append(f["name"].get<std::string>());
    formats.append(f["type"].get<std::string>());
    offsets.append(f["offset"].get<std::size_t>());
  }
  py::dict spec;
  spec["names"] = names;
  spec["formats"] = formats;
  spec["offsets"] = offsets;
  spec["itemsize"] = sizeof(LogRecord);
  return py::module_::import("numpy").attr("dtype")(spec);
}

// The record dtype, built once (module init) and kept for the interpreter's life.
py::object* g_record_dtype = nullptr;

const py::object& RecordDtype() {
  if (g_record_dtype == nullptr) g_record_dtype = new py::object(MakeRecordDtype());
  return *g_record_dtype;
}

// The records as a numpy array that owns the loop's buffer (no copy: the
// vector moves into the array's base capsule).
py::object RecordsToNumpy(std::vector<LogRecord>&& records) {
  const py::object& dtype = RecordDtype();
  auto* owned = new std::vector<LogRecord>(std::move(records));
  py::capsule base(owned, [](void* p) { delete static_cast<std::vector<LogRecord>*>(p); });
  const std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(owned->size())};
  const std::vector<py::ssize_t> strides{static_cast<py::ssize_t>(sizeof(LogRecord))};
  return py::array(py::dtype::from_args(dtype), shape, strides, owned->data(), base);
}

// The record columns as a dict of numpy arrays that share the columns' buffers
// (no copy: each array's base capsule holds a reference to the columns).
py::dict ColumnsToNumpy(std::unique_ptr<RecordColumns> columns) {
  const std::shared_ptr<RecordColumns> owned(std::move(columns));
  const std::vector<py::ssize_t> shape{static_cast<py::ssize_t>(owned->size())};
  auto column = [&](const auto* data) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(data)>>;
    py::capsule base(new std::shared_ptr<RecordColumns>(owned),
                     [](void* p) { delete static_cast<std::shared_ptr<RecordColumns>*>(p); });
    py::array_t<T> a(shape, {static_cast<py::ssize_t>(sizeof(T))}, data, base);
    a.attr("flags").attr("writeable") = false;
    return a;
  };
  py::dict d;
  d["tick"] = column(owned->tick());
  d["x_hat_m"] = column(owned->x_hat_m());
  d["force_command_N"] = column(owned->force_command_N());
  d["flags"] = column(owned->flags());
  return d;
}

py::dict RunLaw(py::object device_arg, py::object law_arg, const PyLoopOptions& po,
                std::optional<ForcePulseRequest> excitation, std::optional<std::string> log_path,
                py::object log_header, py::object before_run, bool keep_records,
                bool keep_columns, const std::string& calibration_dir) {
  std::unique_ptr<Device> owned;
  Device* device = nullptr;
  if (py::isinstance<py::str>(device_arg)) {
    DeviceOpenOptions open;
    open.calibration_dir = calibration_dir;
    owned = OpenDevice(device_arg.cast<std::string>(), open);
    device = owned.get();
  } else {
    device = device_arg.cast<Device*>();  // a bound Device (the caller keeps it)
  }
  DeviceCloser closer{owned.get()};
  if (device->state() == LifecycleState::kUnconfigured) device->Configure();
  const DeviceInfo info = device->Info();
  const nlohmann::json description = ToJson(info);

  LoopOptions o = po.loop;
  o.clock = po.clock ? ParseClockSource(*po.clock)
                     : (info.kind == "sim" ? ClockSource::kLockstep : ClockSource::kHost);
  if (po.rate_hz) {
    o.rate_hz = *po.rate_hz;
  } else if (info.period_s > 0.0) {
    o.rate_hz = 1.0 / info.period_s;
  }
  if (info.kind == "sim" && info.period_s > 0.0 &&
      std::fabs(o.rate_hz * info.period_s - 1.0) > 1e-9) {
    ThrowInvalid("rate ", o.rate_hz, " Hz does not match the simulated device's period T = ",
                 info.period_s, " s (", 1.0 / info.period_s,
                 " Hz): the simulation advances one T per sample; leave rate_hz unset or set T "
                 "in the URI, e.g. sim://phantom?T=",
                 1.0 / o.rate_hz);
  }
  o.Validate();
  if (o.safety.max_force_N == 0.0) o.safety.max_force_N = info.max_force_N;
  const double period_s = 1.0 / o.rate_hz;

  // The law, or a factory period_s -> law called now that the period is known.
  py::object law_obj = law_arg;
  if (!py::isinstance<ControlLaw>(law_obj)) {
    if (!PyCallable_Check(law_obj.ptr())) {
      ThrowInvalid("law must be a ControlLaw or a callable period_s -> ControlLaw, got ",
                   std::string(py::str(py::type::handle_of(law_obj).attr("__name__"))));
    }
    law_obj = law_arg(period_s);
    if (!py::isinstance<ControlLaw>(law_obj)) {
      ThrowInvalid("the law factory returned ",
                   std::string(py::str(py::type::handle_of(law_obj).attr("__name__"))),
                   ", not a ControlLaw");
    }
  }
  ControlLaw& law = law_obj.cast<ControlLaw&>();
  double law_period_s = 0.0;
  const nlohmann::json law_json = DescribeLaw(law, &law_period_s);
  if (law_period_s > 0.0 && std::fabs(law_period_s * o.rate_hz - 1.0) > 1e-9) {
    ThrowInvalid("the law's sample period T = ", law_period_s, " s does not match the loop's ",
                 period_s, " s (", o.rate_hz, " Hz); build the law with T=", period_s);
  }
  auto* py_law = dynamic_cast<PyControlLaw*>(&law);
  if (py_law != nullptr && o.clock != ClockSource::kLockstep) CheckPythonLawKeepsTime(*py_law, o);
  if (py_law != nullptr) py_law->clear_error();
  law.Reset();

  const ForcePulse pulse =
      excitation ? excitation->Resolve(period_s, o.safety.max_force_N) : ForcePulse{};
  PulsedLaw pulsed(law, pulse);
  // Without a pulse the loop runs the law itself (PulsedLaw would only forward).
  ControlLaw& loop_law = pulse.ticks > 0 ? static_cast<ControlLaw&>(pulsed) : law;

  // The description as Python once (before_run gets a copy of it).
  const py::dict description_py = JsonToPy(description);
  nlohmann::json header = nlohmann::json::object();
  if (!before_run.is_none()) {
    py::object extra = before_run(py::dict(description_py));
    if (!extra.is_none()) header = PyToJson(extra, "before_run's return value");
  }
  if (!log_header.is_none()) header.update(PyToJson(log_header, "log_header"));
  header["device"] = description;
  header["law"] = law_json;
  header["law"]["T_s"] = period_s;
  nlohmann::json exc_json = {{"kind", pulse.ticks > 0 ? "force pulse" : "none"},
                             {"pulse_force_N", pulse.force_N},
                             {"pulse_ticks", pulse.ticks},
                             {"pulse_start_tick", pulse.start_tick},
                             {"impulse_Ns", pulse.impulse_Ns()}};
  if (excitation) exc_json["request"] = excitation->Describe();
  header["excitation"] = exc_json;
  header["loop"] = LoopOptionsJson(o);
  o.time_origin_ns = MonotonicNs();
  header["time_origin"] = {{"clock", "CLOCK_MONOTONIC"},
                           {"monotonic_ns", o.time_origin_ns},
                           {"utc", UtcNow()},
                           {"unix_ns", RealtimeNs()}};

  // The envelope: read (GainsEnvelopeError) and checked (GainsRefused) by the
  // loop before the log is created and before any force.
  SpringDamperGains start;
  law.GetGains(&start);
  o.gains = GuardOptions(po, start);
  RealtimeLoop loop(*device, loop_law, o, nullptr);
  const nlohmann::json admitted = loop.Admit();
  if (!admitted.is_null()) header["gains"] = admitted;

  std::unique_ptr<LogWriter> log;
  if (log_path) {
    LogWriterOptions lo;
    lo.flush_interval_s = po.flush_interval_s;
    log = std::make_unique<LogWriter>(*log_path, header, lo);
  }
  std::vector<LogRecord> records;
  const auto n_ticks = static_cast<std::size_t>(std::llround(o.duration_s * o.rate_hz)) + 16;
  if (keep_records) records.reserve(n_ticks);
  std::unique_ptr<RecordColumns> columns;
  if (keep_columns) columns = std::make_unique<RecordColumns>(n_ticks);

  LoopSummary summary;
  {
    loop.set_log(log.get());
    if (keep_records) loop.set_record_buffer(&records);
    loop.set_record_columns(columns.get());
    py::gil_scoped_release release;
    summary = loop.Run();  // ends with zero force commanded
    try {
      device->Deactivate();
    } catch (...) {
    }
    if (owned) owned->Shutdown();
  }
  if (py_law != nullptr && !py_law->last_error().empty()) {
    summary.message += "; the Python law raised: " + py_law->last_error();
  }
  nlohmann::json writer = nullptr;
  if (log) {
    nlohmann::json closing = summary.ToJson();
    py::gil_scoped_release release;
    writer = log->Close(closing).ToJson();
  }
  py::dict result;
  result["summary"] = py::cast(std::move(summary));
  result["records"] = keep_records ? RecordsToNumpy(std::move(records)) : py::none();
  result["columns"] = keep_columns ? py::object(ColumnsToNumpy(std::move(columns))) : py::none();
  result["device"] = description_py;
  // The header as its JSON text: the Python side parses it when asked
  // (LoopRun.header), so a trial that never looks at it does not pay for it.
  result["header_json"] = header.dump();
  result["excitation"] = JsonToPy(header["excitation"]);
  result["log"] = writer.is_null() ? py::none() : JsonToPy(writer);
  result["log_path"] = log_path ? py::object(py::str(*log_path)) : py::none();
  return result;
}

void InitLoop(py::module_& m) {
  py::class_<InstabilityOptions>(m, "InstabilityOptions", R"doc(
The instability detector between the law and the device (safety_monitor.h):
trips on a growing force oscillation (or one the saturation hides) and
zeroes the force for good.)doc")
      .def(py::init<>())
      .def_readwrite("enabled", &InstabilityOptions::enabled)
      .def_readwrite("window_s", &InstabilityOptions::window_s, "window length [s] (0.1)")
      .def_readwrite("growth_ratio", &InstabilityOptions::growth_ratio,
                     "A_k / A_{k-1} that counts as growth, > 1 (1.02)")
      .def_readwrite("growing_windows", &InstabilityOptions::growing_windows,
                     "consecutive growing windows to trip, >= 1 (5)")
      .def_readwrite("min_total_growth", &InstabilityOptions::min_total_growth,
                     "growth over the streak needed to trip, >= 1 (1.25)")
      .def_readwrite("min_amplitude_N", &InstabilityOptions::min_amplitude_N,
                     "amplitudes below this never trip [N] (0.2)")
      .def_readwrite("saturated_windows", &InstabilityOptions::saturated_windows,
                     "consecutive both-way-saturated windows to trip (2)")
      .def("to_dict", [](const InstabilityOptions& i) { return JsonToPy(InstabilityJson(i)); })
      .def("__repr__", [](const InstabilityOptions& i) {
        return "InstabilityOptions(" + InstabilityJson(i).dump() + ")";
      });

  py::class_<SafetyOptions>(m, "SafetyOptions", R"doc(
The safety interlocks between the law and the device, in this order: the
instability detector, the velocity brake, the force saturation; before them
a sample-plausibility check (safety_monitor.h). The period is the loop's.)doc")
      .def(py::init<>())
      .def_readwrite("max_force_N", &SafetyOptions::max_force_N,
                     "saturation [N]; 0 = the device's limit (0.0)")
      .def_readwrite("velocity_limit_m_s", &SafetyOptions::velocity_limit_m_s,
                     "brake above this speed [m/s]; 0 = no brake (1.0)")
      .def_readwrite("brake_damping_Ns_per_m", &SafetyOptions::brake_damping_Ns_per_m,
                     "brake damping [N s/m] (5.0)")
      .def_readwrite("velocity_cutoff_Hz", &SafetyOptions::velocity_cutoff_Hz,
                     "cut-off of the brake's velocity estimate [Hz] (30.0)")
      .def_readwrite("max_plausible_speed_m_s", &SafetyOptions::max_plausible_speed_m_s,
                     "faster x_hat steps are sensor faults [m/s]; 0 = off (20.0)")
      .def_readwrite("instability", &SafetyOptions::instability)
      .def("to_dict", [](const SafetyOptions& s) { return JsonToPy(SafetyJson(s, true)); })
      .def("__repr__", [](const SafetyOptions& s) {
        return "SafetyOptions(" + SafetyJson(s, true).dump() + ")";
      });

  py::class_<RealtimeOptions>(m, "RealtimeOptions", R"doc(
Optional real-time setup of the loop thread; a request that is not permitted
prints one warning saying what to change and the loop carries on.)doc")
      .def(py::init([](int fifo_priority, bool lock_memory, int cpu) {
             RealtimeOptions r;
             r.fifo_priority = fifo_priority;
             r.lock_memory = lock_memory;
             r.cpu = cpu;
             return r;
           }),
           py::kw_only(), py::arg("fifo_priority") = 0, py::arg("lock_memory") = false,
           py::arg("cpu") = -1)
      .def_readwrite("fifo_priority", &RealtimeOptions::fifo_priority,
                     "SCHED_FIFO priority 1..99; 0 = normal scheduling")
      .def_readwrite("lock_memory", &RealtimeOptions::lock_memory, "mlockall before the run")
      .def_readwrite("cpu", &RealtimeOptions::cpu, "pin the loop thread to this CPU; -1 = none")
      .def_readwrite("print_warnings", &RealtimeOptions::print_warnings)
      .def("to_dict", [](const RealtimeOptions& r) { return JsonToPy(RealtimeJson(r)); })
      .def("__repr__", [](const RealtimeOptions& r) {
        return "RealtimeOptions(" + RealtimeJson(r).dump() + ")";
      });

  py::class_<PyLoopOptions>(m, "LoopOptions", R"doc(
Options of one run of the real-time loop (units in the names).

LoopOptions(rate_hz=None, duration_s=10.0, clock=None, *, watchdog_s=0.1,
enable_safety=True, safety=None, realtime=None, flush_interval_s=0.01,
max_consecutive_protocol_errors=3, handle_signals=True).
rate_hz [Hz] None: the device's report rate (a simulated device only runs at
its own 1/T). clock 'host' | 'device' | 'lockstep', None: the device's natural
clock (lockstep on sim://, host on a rig). duration_s [s]: N =
round(duration_s * rate_hz) deadlines. watchdog_s [s]: stop when no fresh
sample arrived for this long. safety: SafetyOptions (max_force_N 0: the
device's limit); realtime: RealtimeOptions. gains: a gains.json the loop
enforces (refuses the run before any force when the law's gains are outside
it, the device serial or the model hash differs, or the file is malformed;
unsafe=True runs anyway and says so in the log header); model: the model file
(or DeviceModel) the run is for; gain_schedule: gain changes during the run,
each checked before it takes effect (a refused one keeps the last allowed
gains and is logged).)doc")
      .def(py::init([](std::optional<double> rate_hz, double duration_s,
                       std::optional<std::string> clock, double watchdog_s, bool enable_safety,
                       std::optional<SafetyOptions> safety, std::optional<RealtimeOptions> realtime,
                       double flush_interval_s, int max_consecutive_protocol_errors,
                       bool handle_signals, std::optional<std::string> gains, bool unsafe,
                       py::object model, py::object gain_schedule) {
             PyLoopOptions p;
             p.gains = gains;
             p.unsafe = unsafe;
             p.model = model;
             if (!gain_schedule.is_none()) p.gain_schedule = PyToJson(gain_schedule, "gain_schedule");
             if (clock) ParseClockSource(*clock);  // a bad name is refused here
             if (rate_hz) CheckPositive(*rate_hz, "loop rate rate_hz", "Hz");
             CheckPositive(duration_s, "duration_s", "s");
             CheckPositive(flush_interval_s, "flush_interval_s", "s");
             p.rate_hz = rate_hz;
             p.clock = clock;
             p.loop.duration_s = duration_s;
             p.loop.watchdog_s = watchdog_s;
             p.loop.enable_safety = enable_safety;
             if (safety) p.loop.safety = *safety;
             if (realtime) p.loop.realtime = *realtime;
             p.flush_interval_s = flush_interval_s;
             p.loop.max_consecutive_protocol_errors = max_consecutive_protocol_errors;
             p.loop.handle_signals = handle_signals;
             return p;
           }),
           py::arg("rate_hz") = py::none(), py::arg("duration_s") = 10.0,
           py::arg("clock") = py::none(), py::kw_only(), py::arg("watchdog_s") = 0.1,
           py::arg("enable_safety") = true, py::arg("safety") = py::none(),
           py::arg("realtime") = py::none(), py::arg("flush_interval_s") = 0.01,
           py::arg("max_consecutive_protocol_errors") = 3, py::arg("handle_signals") = true,
           py::arg("gains") = py::none(), py::arg("unsafe") = false, py::arg("model") = py::none(),
           py::arg("gain_schedule") = py::none())
      .def_property(
          "gains", [](const PyLoopOptions& p) { return p.gains; },
          [](PyLoopOptions& p, std::optional<std::string> v) { p.gains = v; },
          "gains envelope file (gains.json) the loop enforces; None = no envelope")
      .def_property(
          "unsafe", [](const PyLoopOptions& p) { return p.unsafe; },
          [](PyLoopOptions& p, bool v) { p.unsafe = v; },
          "run (and apply scheduled changes) outside the envelope, recorded in the log (False)")
      .def_property(
          "model", [](const PyLoopOptions& p) { return p.model; },
          [](PyLoopOptions& p, py::object v) { p.model = v; },
          "the model the run is for (a model file path or a DeviceModel), checked against the "
          "envelope's model hash; None = not checked")
      .def_property(
          "gain_schedule",
          [](const PyLoopOptions& p) {
            return p.gain_schedule.is_null() ? py::object(py::none()) : JsonToPy(p.gain_schedule);
          },
          [](PyLoopOptions& p, py::object v) {
            p.gain_schedule = v.is_none() ? nlohmann::json() : PyToJson(v, "gain_schedule");
          },
          "gain changes during the run: a list of {t_s, K_N_per_m, B_Ns_per_m, f0_Hz, n, "
          "ramp_s} (missing gains keep the previous step's); each is checked by the loop "
          "against the envelope before it takes effect")
      .def_property(
          "rate_hz", [](const PyLoopOptions& p) { return p.rate_hz; },
          [](PyLoopOptions& p, std::optional<double> v) {
            if (v) CheckPositive(*v, "loop rate rate_hz", "Hz");
            p.rate_hz = v;
          },
          "loop rate [Hz]; None = the device's report rate")
      .def_property(
          "clock", [](const PyLoopOptions& p) { return p.clock; },
          [](PyLoopOptions& p, std::optional<std::string> v) {
            if (v) ParseClockSource(*v);
            p.clock = v;
          },
          "'host' | 'device' | 'lockstep'; None = the device's natural clock")
      .def_property(
          "duration_s", [](const PyLoopOptions& p) { return p.loop.duration_s; },
          [](PyLoopOptions& p, double v) {
            CheckPositive(v, "duration_s", "s");
            p.loop.duration_s = v;
          },
          "run length [s]")
      .def_property(
          "watchdog_s", [](const PyLoopOptions& p) { return p.loop.watchdog_s; },
          [](PyLoopOptions& p, double v) { p.loop.watchdog_s = v; },
          "stop if no fresh sample for this long [s] (0.1)")
      .def_property(
          "enable_safety", [](const PyLoopOptions& p) { return p.loop.enable_safety; },
          [](PyLoopOptions& p, bool v) { p.loop.enable_safety = v; },
          "run the safety monitor between law and device (True)")
      .def_property(
          "max_consecutive_protocol_errors",
          [](const PyLoopOptions& p) { return p.loop.max_consecutive_protocol_errors; },
          [](PyLoopOptions& p, int v) { p.loop.max_consecutive_protocol_errors = v; })
      .def_property(
          "handle_signals", [](const PyLoopOptions& p) { return p.loop.handle_signals; },
          [](PyLoopOptions& p, bool v) { p.loop.handle_signals = v; })
      .def_property(
          "lockstep_timing", [](const PyLoopOptions& p) { return p.loop.lockstep_timing; },
          [](PyLoopOptions& p, bool v) { p.loop.lockstep_timing = v; },
          "Read the host clock every tick of a lockstep run (default True). False, and only "
          "when no log is written: the ticks' times are virtual (tick k at k / rate_hz), "
          "compute_ns and the records' checksum are 0 and there are no compute statistics; "
          "the law, the safety monitor "
          "and every force are unchanged. Ignored on a paced clock and with a log.")
      .def_property(
          "flush_interval_s", [](const PyLoopOptions& p) { return p.flush_interval_s; },
          [](PyLoopOptions& p, double v) {
            CheckPositive(v, "flush_interval_s", "s");
            p.flush_interval_s = v;
          },
          "log writer period [s]; a kill -9 loses at most about this much (0.01)")
      .def_property(
          "safety", [](PyLoopOptions& p) -> SafetyOptions& { return p.loop.safety; },
          [](PyLoopOptions& p, const SafetyOptions& s) { p.loop.safety = s; },
          py::return_value_policy::reference_internal)
      .def_property(
          "realtime", [](PyLoopOptions& p) -> RealtimeOptions& { return p.loop.realtime; },
          [](PyLoopOptions& p, const RealtimeOptions& r) { p.loop.realtime = r; },
          py::return_value_policy::reference_internal)
      .def("to_dict", [](const PyLoopOptions& p) { return JsonToPy(PyLoopOptionsJson(p)); })
      .def("__repr__", [](const PyLoopOptions& p) {
        return "LoopOptions(" + PyLoopOptionsJson(p).dump() + ")";
      });

  py::class_<LoopSummary>(m, "LoopSummary", R"doc(
How a run of the real-time loop ended (realtime_loop.h): reason, message,
usable, the tick counters and the timing statistics.)doc")
      .def_property_readonly("reason", [](const LoopSummary& s) { return ToString(s.reason); },
                             "'completed', 'interrupted', 'stop requested', 'instability', "
                             "'disconnected', 'device error', 'watchdog' or 'log failed'")
      .def_readonly("message", &LoopSummary::message, "one sentence on why the run ended")
      .def_readonly("device_diagnostics", &LoopSummary::device_diagnostics)
      .def_readonly("usable", &LoopSummary::usable,
                    "completed or stopped on request, with force zeroed")
      .def_readonly("deadlines_planned", &LoopSummary::deadlines_planned)
      .def_readonly("deadlines_elapsed", &LoopSummary::deadlines_elapsed)
      .def_readonly("ticks", &LoopSummary::ticks, "ticks that ran (one record each)")
      .def_readonly("samples", &LoopSummary::samples, "ticks that read a fresh sample")
      .def_readonly("overruns", &LoopSummary::overruns, "deadlines with no tick")
      .def_readonly("late_ticks", &LoopSummary::late_ticks)
      .def_readonly("read_timeouts", &LoopSummary::read_timeouts)
      .def_readonly("protocol_errors", &LoopSummary::protocol_errors)
      .def_readonly("saturated_ticks", &LoopSummary::saturated_ticks)
      .def_readonly("brake_ticks", &LoopSummary::brake_ticks)
      .def_readonly("log_ring_dropped", &LoopSummary::log_ring_dropped)
      .def_readonly("elapsed_s", &LoopSummary::elapsed_s, "wall time of the run [s]")
      .def_readonly("last_force_command_N", &LoopSummary::last_force_command_N)
      .def_readonly("force_zeroed", &LoopSummary::force_zeroed)
      .def_readonly("warnings", &LoopSummary::warnings)
      .def_readonly("gain_changes_applied", &LoopSummary::gain_changes_applied,
                    "scheduled gain changes that took effect")
      .def_readonly("gain_changes_refused", &LoopSummary::gain_changes_refused,
                    "gain changes refused by the envelope (the last allowed gains stayed)")
      .def_property_readonly(
          "gains", [](const LoopSummary& s) { return JsonToPy(s.gains); },
          "the envelope check and gain-change events (dict), None without envelope or schedule")
      .def_property_readonly(
          "statistics", [](const LoopSummary& s) { return JsonToPy(s.statistics.ToJson()); },
          "period, wake-up, compute and latency statistics (dict)")
      .def_property_readonly("completed",
                             [](const LoopSummary& s) { return s.reason == StopReason::kCompleted; })
      .def("report", &LoopSummary::Report, "the multi-line end-of-run printout")
      .def("to_dict", [](const LoopSummary& s) { return JsonToPy(s.ToJson()); })
      .def("__repr__", [](const LoopSummary& s) {
        return "LoopSummary(reason='" + std::string(ToString(s.reason)) + "', ticks=" +
               std::to_string(s.ticks) + ", message='" + s.message + "')";
      });

  py::class_<ForcePulseRequest>(m, "ForcePulse", R"doc(
An open-loop force pulse the loop commands in place of the law's force
(the law still runs on every sample), the same on every device.

ForcePulse(amplitude_N, duration_s, start_s=0.0): amplitude_N [N] held for
round(duration_s / T) >= 1 samples from sample round(start_s / T); refused
when |amplitude_N| exceeds the loop's force limit.
ForcePulse.from_impulse(impulse_Ns, start_s=0.0): the impulse J [N s] as F_p =
J / (M T) over M = ceil(|J| / (F_max T)) samples, F_max the loop's force limit
(the Section VI impulse on a device whose velocity cannot be set).)doc")
      .def(py::init([](double amplitude_N, double duration_s, double start_s) {
             ForcePulseRequest r;
             r.amplitude_N = amplitude_N;
             r.duration_s = duration_s;
             r.start_s = start_s;
             r.Validate();
             return r;
           }),
           py::arg("amplitude_N"), py::arg("duration_s"), py::arg("start_s") = 0.0)
      .def_static(
          "from_impulse",
          [](double impulse_Ns, double start_s) {
            ForcePulseRequest r;
            r.impulse_Ns = impulse_Ns;
            r.start_s = start_s;
            r.Validate();
            return r;
          },
          py::arg("impulse_Ns"), py::arg("start_s") = 0.0)
      .def_readonly("amplitude_N", &ForcePulseRequest::amplitude_N, "0 for an impulse")
      .def_readonly("duration_s", &ForcePulseRequest::duration_s, "0 for an impulse")
      .def_readonly("start_s", &ForcePulseRequest::start_s)
      .def_readonly("impulse_Ns", &ForcePulseRequest::impulse_Ns, "0 for a stated pulse")
      .def(
          "resolve",
          [](const ForcePulseRequest& r, double period_s, double max_force_N) {
            const ForcePulse p = r.Resolve(period_s, max_force_N);
            py::dict d;
            d["pulse_force_N"] = p.force_N;
            d["pulse_ticks"] = p.ticks;
            d["pulse_start_tick"] = p.start_tick;
            d["impulse_Ns"] = p.impulse_Ns();
            return d;
          },
          py::arg("period_s"), py::arg("max_force_N"),
          "The pulse at sample period period_s [s] under the force limit max_force_N [N] "
          "(0: none): dict pulse_force_N, pulse_ticks, pulse_start_tick, impulse_Ns.")
      .def("__repr__", [](const ForcePulseRequest& r) { return "ForcePulse(" + r.Describe() + ")"; });

  m.def("run_law", &RunLaw, py::arg("device"), py::arg("law"), py::arg("options"),
        py::kw_only(), py::arg("excitation") = py::none(), py::arg("log_path") = py::none(),
        py::arg("log_header") = py::none(), py::arg("before_run") = py::none(),
        py::arg("keep_records") = true, py::arg("keep_columns") = false,
        py::arg("calibration_dir") = "",
        R"doc(
Run `law` (any ControlLaw, C++ or a Python subclass) on `device` (a URI, or
a Device object the caller keeps) with the real-time loop, logging every tick.
Use hapticrig.loop.run_law, which wraps this.

options: LoopOptions. excitation: ForcePulse or None. before_run(description:
dict) is called with the opened device's description before the first tick;
it may raise to refuse the run, and the dict it returns is merged into the log
header (as is log_header). A Python law on a paced clock is refused when its
update cannot keep time. Returns a dict: summary (LoopSummary), records (numpy
structured array of the log's record dtype, or None), columns (with
keep_columns: dict of read-only arrays tick, x_hat_m, force_command_N, flags,
the records' values without the records, or None), device, header, log
(writer counters or None), log_path; header_json is the log header as JSON
text. The GIL is released while the loop runs; SIGINT/SIGTERM end it cleanly.)doc");
  m.attr("LOG_RECORD_DTYPE") = RecordDtype();
  py::register_exception<EnvelopeError>(m, "GainsEnvelopeError", PyExc_ValueError);
  py::register_exception<GainsRefused>(m, "GainsRefused", PyExc_ValueError);
  m.def(
      "read_gains_envelope",
      [](const std::string& path) {
        const GainsEnvelope e = GainsEnvelope::Load(path);
        nlohmann::json j = e.Describe();
        nlohmann::json regions = nlohmann::json::array();
        for (const EnvelopeRegion& r : e.regions) {
          regions.push_back({{"name", r.name},
                             {"n", r.n},
                             {"f0_Hz", {r.f0_low_Hz, r.f0_high_Hz}},
                             {"B_Ns_per_m", {r.B_low_Ns_per_m, r.B_high_Ns_per_m}},
                             {"K_N_per_m", {r.K_low_N_per_m, r.K_high_N_per_m}},
                             {"margin", r.margin}});
        }
        j["regions"] = regions;
        j["criterion"] = e.criterion;
        return JsonToPy(j);
      },
      py::arg("path"),
      R"doc(
Read and validate a gains envelope with the C++ reader the loop uses
(safety/gains_envelope.h); raises GainsEnvelopeError (a ValueError) naming
the file and the field. Returns a dict: file, schema, model_hash,
device_serial, model_file, limit_basis, criterion, regions (name, n, f0_Hz,
B_Ns_per_m, K_N_per_m, margin).)doc");
  m.def(
      "check_gains_envelope",
      [](const std::string& path, double K, double B, double f0, int n, const std::string& uri,
         const std::string& serial, py::object model) {
        const GainsEnvelope e = GainsEnvelope::Load(path);
        DeviceBinding binding{uri, serial, "", std::nullopt};
        if (py::isinstance<DeviceModel>(model)) {
          binding.model = model.cast<DeviceModel>();
        } else if (!model.is_none()) {
          binding.model_file = py::str(py::module_::import("os").attr("fspath")(model));
        }
        std::vector<std::string> violations = CheckDevice(e, binding);
        EnvelopeCheck c = CheckGains(e, SpringDamperGains{K, B, f0, n});
        violations.insert(violations.end(), c.violations.begin(), c.violations.end());
        c.violations = violations;
        c.inside = violations.empty();
        return JsonToPy(c.ToJson());
      },
      py::arg("path"), py::arg("K_N_per_m"), py::arg("B_Ns_per_m"), py::arg("f0_Hz"),
      py::arg("n"), py::kw_only(), py::arg("uri") = "", py::arg("serial") = "",
      py::arg("model") = py::none(),
      R"doc(
The loop's envelope check of gains K [N/m], B [Ns/m], f0 [Hz], n for the
device with `serial` (at `uri`) and the model the run is for (a model file
or DeviceModel, None: not checked). Returns a dict: inside, violations (one
sentence each, binding first), region, limit_K_N_per_m [N/m].)doc");
  m.def(
      "gains_model_hash",
      [](py::object model) {
        const nlohmann::json j = py::isinstance<DeviceModel>(model)
                                     ? model.cast<DeviceModel>().ToJson()
                                     : PyToJson(model, "model");
        return ModelHash(j);
      },
      py::arg("model"),
      "The envelope's model_hash of a model (DeviceModel or dict), computed in C++.");
  m.def(
      "read_log_header", [](const std::string& path) { return JsonToPy(ReadLogHeader(path)); },
      py::arg("path"), "The JSON header of a hapticrig log file (C++ reader).");
}

const Registrar kReg(60, "loop", &InitLoop);

}  // namespace
}  // namespace hapticrig::bindings
