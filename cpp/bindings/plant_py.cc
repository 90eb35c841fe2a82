// Bindings for cpp/include/hapticrig/plant/plant.h.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "hapticrig/plant/plant.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

void InitPlant(py::module_& m) {
  py::class_<HumanCoupling>(m, "HumanCoupling", R"doc(
The human of Eq. (1) rigidly coupled to the device, plus an exogenous force:
F_h = F_ext - m_h x'' - b_h x' - k_h (x - hand_position).

m_h [kg], b_h [Ns/m], k_h [N/m], hand_position [m], force [N] (constant),
force_schedule [N] per sample (entry i held over [iT, (i+1)T), last value held).)doc")
      .def(py::init([](double m_h, double b_h, double k_h, double hand_position, double force,
                       std::vector<double> force_schedule) {
             HumanCoupling h;
             h.m_h_kg = m_h;
             h.b_h_Ns_per_m = b_h;
             h.k_h_N_per_m = k_h;
             h.hand_position_m = hand_position;
             h.force_N = force;
             h.force_schedule_N = std::move(force_schedule);
             h.Validate();
             return h;
           }),
           py::kw_only(), py::arg("m_h") = 0.0, py::arg("b_h") = 0.0, py::arg("k_h") = 0.0,
           py::arg("hand_position") = 0.0, py::arg("force") = 0.0,
           py::arg("force_schedule") = std::vector<double>{})
      .def_readwrite("m_h", &HumanCoupling::m_h_kg, "hand mass [kg]")
      .def_readwrite("b_h", &HumanCoupling::b_h_Ns_per_m, "hand damping [Ns/m]")
      .def_readwrite("k_h", &HumanCoupling::k_h_N_per_m, "hand stiffness [N/m]")
      .def_readwrite("hand_position", &HumanCoupling::hand_position_m, "hand spring rest position [m]")
      .def_readwrite("force", &HumanCoupling::force_N, "exogenous force [N]")
      .def_readwrite("force_schedule", &HumanCoupling::force_schedule_N, "per-sample force [N]")
      .def_property_readonly("present", &HumanCoupling::present)
      .def("__repr__", [](const HumanCoupling& h) {
        return py::str("HumanCoupling(m_h={}, b_h={}, k_h={}, hand_position={}, force={}, "
                       "schedule={} samples)")
            .format(h.m_h_kg, h.b_h_Ns_per_m, h.k_h_N_per_m, h.hand_position_m, h.force_N,
                    h.force_schedule_N.size());
      });

  py::class_<PlantOptions>(m, "PlantOptions", R"doc(
Integrator knobs. event_substeps: brackets per interval for the first velocity
zero with a hand spring (>= 1); event_tolerance [s]: width to which such a
zero is located (0: to rounding). Uncoupled events are exact.)doc")
      .def(py::init([](int event_substeps, double event_tolerance) {
             PlantOptions o;
             o.event_substeps = event_substeps;
             o.event_tolerance_s = event_tolerance;
             o.Validate();
             return o;
           }),
           py::kw_only(), py::arg("event_substeps") = 2, py::arg("event_tolerance") = 0.0)
      .def_readwrite("event_substeps", &PlantOptions::event_substeps)
      .def_readwrite("event_tolerance", &PlantOptions::event_tolerance_s);

  py::class_<PlantParameters>(m, "PlantParameters", R"doc(
Everything physical about a simulated scene (SI): m [kg], b [Ns/m], c [N],
delta [m], kappa (Fig. 3, in [0, 1]), T [s], td [s], max_force [N] (0: none),
human (HumanCoupling), x0 [m], v0 [m/s].)doc")
      .def(py::init([](double m_, double b, double c, double delta, double kappa, double T,
                       double td, double max_force, HumanCoupling human, double x0, double v0) {
             PlantParameters p;
             p.m_kg = m_;
             p.b_Ns_per_m = b;
             p.c_N = c;
             p.delta_m = delta;
             p.kappa = kappa;
             p.T_s = T;
             p.td_s = td;
             p.max_force_N = max_force;
             p.human = std::move(human);
             p.x0_m = x0;
             p.v0_m_s = v0;
             p.Validate();
             return p;
           }),
           py::kw_only(), py::arg("m"), py::arg("b") = 0.0, py::arg("c") = 0.0,
           py::arg("delta") = 0.0, py::arg("kappa") = 0.5, py::arg("T") = 0.001,
           py::arg("td") = 0.0, py::arg("max_force") = 0.0, py::arg("human") = HumanCoupling{},
           py::arg("x0") = 0.0, py::arg("v0") = 0.0)
      .def_static("from_model", &PlantParameters::FromModel, py::arg("model"))
      .def_readwrite("m", &PlantParameters::m_kg)
      .def_readwrite("b", &PlantParameters::b_Ns_per_m)
      .def_readwrite("c", &PlantParameters::c_N)
      .def_readwrite("delta", &PlantParameters::delta_m)
      .def_readwrite("kappa", &PlantParameters::kappa)
      .def_readwrite("T", &PlantParameters::T_s)
      .def_readwrite("td", &PlantParameters::td_s)
      .def_readwrite("max_force", &PlantParameters::max_force_N)
      .def_readwrite("human", &PlantParameters::human)
      .def_readwrite("x0", &PlantParameters::x0_m)
      .def_readwrite("v0", &PlantParameters::v0_m_s)
      .def("validate", &PlantParameters::Validate);

  py::class_<Plant>(m, "Plant", R"doc(
The sampled nonlinear hybrid plant of Fig. 2(a) (exact between friction events).
set_command(F) holds F [N] (ZOH) from now; advance() moves one period T.)doc")
      .def(py::init<const PlantParameters&, const PlantOptions&>(), py::arg("params"),
           py::arg("options") = PlantOptions{})
      .def("reset", py::overload_cast<>(&Plant::Reset), "Back to t = 0 at (x0, v0).")
      .def("reset_to", &Plant::ResetTo, py::arg("x"), py::arg("v"),
           "Back to t = 0 at (x [m], v [m/s]); parameters unchanged.")
      .def("set_command", &Plant::SetCommand, py::arg("force_N"))
      .def("set_human_force", &Plant::SetHumanForce, py::arg("force_N"))
      .def("set_hand_position", &Plant::SetHandPosition, py::arg("x_m"))
      .def(
          "advance",
          [](Plant& p, std::uint64_t steps) {
            for (std::uint64_t i = 0; i < steps; ++i) p.Advance();
          },
          py::arg("steps") = 1, py::call_guard<py::gil_scoped_release>(),
          "Advance `steps` sample periods with the held command.")
      .def_property_readonly("time", &Plant::time_s, "[s]")
      .def_property_readonly("sample_index", &Plant::sample_index)
      .def_property_readonly("position", &Plant::position_m, "true x [m]")
      .def_property_readonly("velocity", &Plant::velocity_m_s, "true x' [m/s]")
      .def_property_readonly("stuck", &Plant::stuck)
      .def_property_readonly("encoder_counts", &Plant::encoder_counts)
      .def_property_readonly("measured_position", &Plant::measured_position_m, "x_hat [m]")
      .def_property_readonly("human_force", &Plant::human_force_N, "F_h [N]")
      .def_property_readonly("command", &Plant::command_N, "held command after saturation [N]")
      .def_property_readonly("friction_events", &Plant::friction_events)
      .def_property_readonly("friction_work", &Plant::friction_work_J, "[J]")
      .def_property_readonly("parameters", &Plant::parameters)
      // Plant elements (issue 14): with a structural mode position/velocity are the motor side.
      .def_property_readonly("handle_position", &Plant::handle_position_m,
                             "handle-side x2 [m] (x without a structural mode)")
      .def_property_readonly("handle_velocity", &Plant::handle_velocity_m_s,
                             "handle-side x2' [m/s] (x' without a structural mode)")
      .def_property_readonly("actuator_force", &Plant::actuator_force_N,
                             "amplifier output F_a [N] (the held command without amp_bw_hz)")
      .def_property_readonly("general_path", &Plant::general_path,
                             "True when integrated on the general (full linear state) path");

  m.def("quantize_position", &QuantizePosition, py::arg("x"), py::arg("delta"), py::arg("kappa"),
        "Encoder counts floor(x/delta + kappa) of Fig. 3.");
}

const Registrar kReg(20, "plant", &InitPlant);

}  // namespace
}  // namespace hapticrig::bindings
