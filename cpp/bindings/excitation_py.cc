// Bindings for cpp/include/hapticrig/excitation/ (the identification excitation:
// signals, and trials played through the real-time loop). Registered after
// sysid_py.cc, whose IdentificationRecord an ExcitationRun holds.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <memory>
#include <string>
#include <vector>

#include "hapticrig/device/device_factory.h"
#include "hapticrig/excitation/excitation.h"
#include "hapticrig/excitation/excitation_law.h"
#include "json_cast.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

py::array_t<double> ToArray(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

void InitExcitation(py::module_& m) {
  py::class_<ExcitationOptions>(m, "ExcitationOptions", R"doc(
Options of run_excitation (see hapticrig/excitation/excitation.h): kind
("chirp", "multisine", "prbs"), duration_s, amplitude_N, band f_start_Hz ..
f_stop_Hz, taper_s, rest_s between trials, centring_stiffness_N_per_m,
position_range_m, max_force_N, force_noise_N (unrecorded actuator noise),
trials, seed, clock, log_dir.)doc")
      .def(py::init<>())
      .def_property(
          "kind", [](const ExcitationOptions& o) { return std::string(hapticrig::ToString(o.kind)); },
          [](ExcitationOptions& o, const std::string& s) { o.kind = ExcitationKindFromString(s); })
      .def_readwrite("duration_s", &ExcitationOptions::duration_s)
      .def_readwrite("amplitude_N", &ExcitationOptions::amplitude_N)
      .def_readwrite("high_band_amplitude_N", &ExcitationOptions::high_band_amplitude_N,
                     "high-band chirp amplitude [N] added over the trial (0: none)")
      .def_readwrite("high_band_start_Hz", &ExcitationOptions::high_band_start_Hz)
      .def_readwrite("high_band_stop_Hz", &ExcitationOptions::high_band_stop_Hz,
                     "high-band sweep end [Hz]; 0: 0.25 / T")
      .def_readwrite("f_start_Hz", &ExcitationOptions::f_start_Hz)
      .def_readwrite("f_stop_Hz", &ExcitationOptions::f_stop_Hz)
      .def_readwrite("logarithmic_sweep", &ExcitationOptions::logarithmic_sweep)
      .def_readwrite("taper_s", &ExcitationOptions::taper_s)
      .def_readwrite("num_tones", &ExcitationOptions::num_tones)
      .def_readwrite("seed", &ExcitationOptions::seed)
      .def_readwrite("rest_s", &ExcitationOptions::rest_s)
      .def_readwrite("centring_stiffness_N_per_m", &ExcitationOptions::centring_stiffness_N_per_m)
      .def_readwrite("position_range_m", &ExcitationOptions::position_range_m)
      .def_readwrite("max_force_N", &ExcitationOptions::max_force_N)
      .def_readwrite("force_noise_N", &ExcitationOptions::force_noise_N)
      .def_readwrite("breakaway_cycles", &ExcitationOptions::breakaway_cycles,
                     "dwell-and-ramp cycles after the signal (stiction); 0: none")
      .def_readwrite("breakaway_cycle_s", &ExcitationOptions::breakaway_cycle_s,
                     "length of each breakaway cycle [s]")
      .def_readwrite("breakaway_dwell_s", &ExcitationOptions::breakaway_dwell_s,
                     "rest before each ramp [s]")
      .def_readwrite("breakaway_ramp_N_per_s", &ExcitationOptions::breakaway_ramp_N_per_s,
                     "breakaway ramp rate [N/s]")
      .def_readwrite("breakaway_peak_N", &ExcitationOptions::breakaway_peak_N,
                     "breakaway ramp ceiling [N] (lowered to the force limit)")
      .def_readwrite("breakaway_motion_m", &ExcitationOptions::breakaway_motion_m,
                     "motion that ends a ramp [m]; 0: 5 encoder counts")
      .def_readwrite("trials", &ExcitationOptions::trials)
      .def_readwrite("clock", &ExcitationOptions::clock,
                     "loop clock: auto (lockstep on sim, device clock otherwise), host, device, "
                     "lockstep")
      .def_readwrite("watchdog_s", &ExcitationOptions::watchdog_s,
                     "the loop's watchdog: stop a trial after this long without a fresh "
                     "sample [s]")
      .def_readwrite("log_dir", &ExcitationOptions::log_dir,
                     "directory of the trial logs trial_NN.hrlog / rest_NN.hrlog (\"\": none, "
                     "records from the loop's in-memory copy)")
      .def("validate", &ExcitationOptions::Validate);

  py::class_<ExcitationSummary>(m, "ExcitationSummary")
      .def_readonly("usable", &ExcitationSummary::usable)
      .def_readonly("message", &ExcitationSummary::message)
      .def_readonly("warnings", &ExcitationSummary::warnings)
      .def_readonly("trials_recorded", &ExcitationSummary::trials_recorded)
      .def_readonly("peak_force_N", &ExcitationSummary::peak_force_N)
      .def_readonly("peak_excursion_m", &ExcitationSummary::peak_excursion_m)
      .def_readonly("saturated_fraction", &ExcitationSummary::saturated_fraction)
      .def_readonly("breakaway_forces_N", &ExcitationSummary::breakaway_forces_N,
                    "ramp force [N] at each breakaway seen, over all trials")
      .def_readonly("breakaway_misses", &ExcitationSummary::breakaway_misses,
                    "breakaway ramps that reached the peak without motion")
      .def("brief_report", &ExcitationSummary::BriefReport);

  py::class_<ExcitationRun>(m, "ExcitationRun",
                            "records (one per trial), summary, log_paths (one per trial), "
                            "rest_log_paths, clock.")
      .def_readonly("records", &ExcitationRun::records)
      .def_readonly("summary", &ExcitationRun::summary)
      .def_readonly("log_paths", &ExcitationRun::log_paths)
      .def_readonly("rest_log_paths", &ExcitationRun::rest_log_paths)
      .def_readonly("clock", &ExcitationRun::clock);

  m.def(
      "excitation_signal",
      [](const ExcitationOptions& o, double period) {
        return ToArray(ExcitationSignal(o, period));
      },
      py::arg("options"), py::arg("period"), "The excitation u_k [N] for sample period [s].");

  m.def(
      "run_excitation",
      [](const std::string& uri, const ExcitationOptions& o, const std::string& calibration_dir) {
        py::gil_scoped_release release;
        DeviceOpenOptions open;
        open.calibration_dir = calibration_dir;
        std::unique_ptr<Device> device = OpenDevice(uri, open);
        ExcitationRun run = RunExcitation(*device, o);
        const DeviceInfo info = device->Info();
        device->Shutdown();
        py::gil_scoped_acquire acquire;
        return py::make_tuple(std::move(run), JsonToPy(ToJson(info)));
      },
      py::arg("uri"), py::arg("options"), py::arg("calibration_dir") = "",
      "Open the device at uri, play options.trials excitation trials through the\n"
      "real-time loop (logged to options.log_dir) and return (ExcitationRun, device_info).");
  // The same on a device the caller opened (and may have configured), e.g. to
  // act between configuring it and the first tick; the caller shuts it down.
  m.def(
      "run_excitation",
      [](Device& device, const ExcitationOptions& o) {
        ExcitationRun run;
        DeviceInfo info;
        {
          py::gil_scoped_release release;
          run = RunExcitation(device, o);
          info = device.Info();
        }
        return py::make_tuple(std::move(run), JsonToPy(ToJson(info)));
      },
      py::arg("device"), py::arg("options"),
      "Play options.trials excitation trials on an opened device (configured and\n"
      "activated if needed, left inactive) and return (ExcitationRun, device_info).");
}

const Registrar kReg(45, "excitation", &InitExcitation);

}  // namespace
}  // namespace hapticrig::bindings
