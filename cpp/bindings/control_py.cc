// Bindings for cpp/include/hapticrig/control/ (the virtual environments).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "control_law_trampoline.h"
#include "hapticrig/control/linear_law.h"
#include "hapticrig/control/lti_law.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/control/virtual_wall.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

py::array_t<double> ToArray(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

SpringDamperParameters MakeParams(double K, double B, double f0, int n, int k, double T) {
  SpringDamperParameters p;
  p.K_N_per_m = K;
  p.B_Ns_per_m = B;
  p.f0_Hz = f0;
  p.n = n;
  p.k = k;
  p.T_s = T;
  return p;
}

void InitControl(py::module_& m) {
  py::class_<ControlLaw, PyControlLaw>(m, "ControlLaw", R"doc(
A virtual environment: x_hat [m] in, actuator force [N] out, once per sample.
Sign convention: the force pushes the mass, F = -(q * x_hat), so a spring
returns -K x_hat. Subclass in Python by defining update(x_hat) -> float and
reset() (call super().__init__()); an exception or NaN stops a simulation
with an error naming it.)doc")
      .def(py::init<>())
      .def("update", &ControlLaw::Update, py::arg("x_hat"), "One sample: x_hat [m] -> force [N].")
      .def("reset", &ControlLaw::Reset, "All internal states back to zero.")
      .def("velocity_estimate", &ControlLaw::velocity_estimate_m_s,
           "Velocity estimate of the last update [m/s] (NaN if none).")
      .def_property_readonly("last_error", [](const ControlLaw& law) -> py::object {
        if (auto* p = dynamic_cast<const PyControlLaw*>(&law); p && !p->last_error().empty()) {
          return py::str(p->last_error());
        }
        return py::none();
      });

  m.attr("MAX_FILTER_ORDER") = VelocityFilter::kMaxOrder;  // n in [0, MAX_FILTER_ORDER]
  py::class_<LinearLaw, ControlLaw>(m, "LinearLaw", "A linear time-invariant law F = -Q(z) x_hat.")
      .def(
          "impulse_response",
          [](const LinearLaw& law, std::size_t n) { return ToArray(law.ImpulseResponse(n)); },
          py::arg("n"), "q(0..n-1) of Q(z) [N/m], from the law's own update on a unit impulse.");

  py::class_<SpringDamperLaw, LinearLaw>(m, "SpringDamperLaw", R"doc(
The virtual spring and damper of Eq. (15): Q(z) = [K + B H(z)^n D(z)] z^-k.
K [N/m], B [Ns/m], f0 [Hz] (cut-off of each of the n first-order low-pass
filters, Eq. 3), n >= 0, k software delay [samples], T sample period [s].
B = 0 runs no velocity filter (velocity_estimate() is NaN).)doc")
      .def(py::init([](double K, double B, double f0, int n, int k, double T) {
             return SpringDamperLaw(MakeParams(K, B, f0, n, k, T));
           }),
           py::arg("K"), py::arg("B") = 0.0, py::arg("f0") = 0.0, py::arg("n") = 0,
           py::arg("k") = 0, py::arg("T") = 0.001)
      .def_property_readonly("K", [](const SpringDamperLaw& l) { return l.parameters().K_N_per_m; })
      .def_property_readonly("B", [](const SpringDamperLaw& l) { return l.parameters().B_Ns_per_m; })
      .def_property_readonly("f0", [](const SpringDamperLaw& l) { return l.parameters().f0_Hz; })
      .def_property_readonly("n", [](const SpringDamperLaw& l) { return l.parameters().n; })
      .def_property_readonly("k", [](const SpringDamperLaw& l) { return l.parameters().k; })
      .def_property_readonly("T", [](const SpringDamperLaw& l) { return l.parameters().T_s; })
      .def("__repr__", [](const SpringDamperLaw& l) {
        const auto& p = l.parameters();
        return py::str("SpringDamperLaw(K={}, B={}, f0={}, n={}, k={}, T={})")
            .format(p.K_N_per_m, p.B_Ns_per_m, p.f0_Hz, p.n, p.k, p.T_s);
      });

  py::class_<LtiLaw, LinearLaw>(m, "LtiLaw", R"doc(
A general causal LTI law: a cascade of sections N(z^-1)/D(z^-1) [N/m] in
transposed direct form II. Build with LtiLaw.from_tf(num, den) or
LtiLaw.from_sos(rows of [b0, b1, b2, a0, a1, a2]).)doc")
      .def_static(
          "from_tf",
          [](std::vector<double> num, std::vector<double> den) {
            return LtiLaw::FromTransferFunction(std::move(num), std::move(den));
          },
          py::arg("num"), py::arg("den"), "Q(z) = num(z^-1)/den(z^-1), coefficients of z^0, z^-1, ...")
      .def_static("from_sos", &LtiLaw::FromSecondOrderSections, py::arg("sos"),
                  "Cascade of second-order sections, rows [b0, b1, b2, a0, a1, a2].");

  py::class_<VirtualWall, ControlLaw>(m, "VirtualWall", R"doc(
A unilateral wall at wall_position [m]: the spring-damper of Eq. (15) acting
only on penetration (direction +1: wall occupies x > wall_position, -1: x <
wall_position) and never pulling. impulse_response(n) is q of the law in contact.)doc")
      .def(py::init([](double K, double B, double f0, int n, int k, double T, double wall_position,
                       int direction) {
             VirtualWallParameters p;
             p.contact = MakeParams(K, B, f0, n, k, T);
             p.wall_position_m = wall_position;
             p.direction = direction;
             return VirtualWall(p);
           }),
           py::arg("K"), py::arg("B") = 0.0, py::arg("f0") = 0.0, py::arg("n") = 0,
           py::arg("k") = 0, py::arg("T") = 0.001, py::kw_only(), py::arg("wall_position") = 0.0,
           py::arg("direction") = 1)
      .def(
          "impulse_response",
          [](const VirtualWall& w, std::size_t n) { return ToArray(w.ImpulseResponse(n)); },
          py::arg("n"))
      .def_property_readonly("T", [](const VirtualWall& w) { return w.parameters().contact.T_s; })
      .def_property_readonly("wall_position",
                             [](const VirtualWall& w) { return w.parameters().wall_position_m; })
      .def_property_readonly("direction", [](const VirtualWall& w) { return w.parameters().direction; });
}

const Registrar kReg(20, "control", &InitControl);

}  // namespace
}  // namespace hapticrig::bindings
