// Bindings for the simulated device (transport/sim_device.h) and lockstep
// running (loop/lockstep.h).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "control_law_trampoline.h"
#include "hapticrig/loop/lockstep.h"
#include "hapticrig/transport/sim_device.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

template <typename T>
py::array_t<T> ToArray(const std::vector<T>& v) {
  py::array_t<T> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

void InitSim(py::module_& m) {
  py::class_<SimDevice, Device>(m, "SimDevice", R"doc(
The simulated device: the plant of Fig. 2(a) behind the Device lifecycle.
The first read() after configure() returns the t = 0 sample, each later
read() advances the plant by T; write(F) is held (ZOH) and applied td later.

SimDevice(model, *, kappa=0.5, human=None, x0=0.0, v0=0.0, event_substeps=2,
event_tolerance=0.0, uri=""): model is a DeviceModel; kappa the encoder
initialization (Fig. 3); human a HumanCoupling; x0 [m], v0 [m/s].)doc")
      .def(py::init([](const DeviceModel& model, double kappa, std::optional<HumanCoupling> human,
                       double x0, double v0, int event_substeps, double event_tolerance,
                       std::string uri) {
             SimDeviceOptions o;
             o.kappa = kappa;
             if (human) o.human = *human;
             o.x0_m = x0;
             o.v0_m_s = v0;
             o.plant.event_substeps = event_substeps;
             o.plant.event_tolerance_s = event_tolerance;
             o.uri = std::move(uri);
             return std::make_unique<SimDevice>(model, o);
           }),
           py::arg("model"), py::kw_only(), py::arg("kappa") = 0.5, py::arg("human") = py::none(),
           py::arg("x0") = 0.0, py::arg("v0") = 0.0, py::arg("event_substeps") = 2,
           py::arg("event_tolerance") = 0.0, py::arg("uri") = "")
      .def_property_readonly("model", &SimDevice::model, "the DeviceModel simulated")
      .def_property_readonly(
          "plant", [](SimDevice& d) -> Plant& { return d.plant(); }, py::return_value_policy::reference_internal,
          "the plant (ground truth)")
      .def_property_readonly("kappa", [](const SimDevice& d) { return d.options().kappa; })
      .def_property_readonly("human", [](const SimDevice& d) { return d.options().human; })
      .def_property_readonly("x0", [](const SimDevice& d) { return d.options().x0_m; })
      .def_property_readonly("v0", [](const SimDevice& d) { return d.options().v0_m_s; })
      .def(
          "reset_state",
          [](SimDevice& d, std::optional<double> x, std::optional<double> v) {
            d.ResetState(x.value_or(d.options().x0_m), v.value_or(d.options().v0_m_s));
          },
          py::arg("x") = py::none(), py::arg("v") = py::none(),
          "Back to t = 0 at (x [m], v [m/s]) (default: the configured x0, v0, which stay "
          "unchanged); the next read is the t = 0 sample.")
      .def("set_human", &SimDevice::SetHuman, py::arg("human"),
           "Replace the human coupling (back to t = 0).");

  py::class_<LockstepSummary>(m, "LockstepSummary", "How a lockstep run ended.")
      .def_readonly("ok", &LockstepSummary::ok)
      .def_readonly("ticks_run", &LockstepSummary::ticks_run)
      .def_readonly("status", &LockstepSummary::status)
      .def_readonly("message", &LockstepSummary::message)
      .def("brief_report", &LockstepSummary::BriefReport)
      .def("__repr__", [](const LockstepSummary& s) { return s.BriefReport(); });

  m.def(
      "run_lockstep",
      [](Device& device, ControlLaw& law, std::uint64_t num_ticks) {
        auto* py_law = dynamic_cast<PyControlLaw*>(&law);
        if (py_law) py_law->clear_error();
        LockstepRecord rec;
        LockstepSummary summary;
        {
          py::gil_scoped_release release;
          LockstepOptions o;
          o.num_ticks = num_ticks;
          summary = RunLockstep(device, law, o, &rec);
        }
        if (!summary.ok && py_law && !py_law->last_error().empty()) {
          summary.message += "; the law raised: " + py_law->last_error();
        }
        py::dict d;
        d["t"] = ToArray(rec.t_s);
        d["x"] = ToArray(rec.x_m);
        d["v"] = ToArray(rec.v_m_s);
        d["x_hat"] = ToArray(rec.x_hat_m);
        d["counts"] = ToArray(rec.counts);
        d["v_hat"] = ToArray(rec.v_hat_m_s);
        d["F_a"] = ToArray(rec.F_a_N);
        d["F_h"] = ToArray(rec.F_h_N);
        return py::make_tuple(summary, d);
      },
      py::arg("device"), py::arg("law"), py::arg("num_ticks"),
      R"doc(Run read -> law -> write num_ticks times as fast as possible (GIL released).
The device must be active. Returns (LockstepSummary, dict of numpy arrays
t [s], x [m], v [m/s], x_hat [m], counts, v_hat [m/s], F_a [N], F_h [N]),
trimmed to the ticks run.)doc");
}

const Registrar kReg(30, "sim", &InitSim);

}  // namespace
}  // namespace hapticrig::bindings
