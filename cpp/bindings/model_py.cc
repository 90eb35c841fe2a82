// Bindings for cpp/include/hapticrig/model/device_model.h
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <map>
#include <string>

#include "hapticrig/model/device_model.h"
#include "json_cast.h"
#include "registry.h"

namespace py = pybind11;

namespace hapticrig::bindings {
namespace {

void InitModel(py::module_& m) {
  py::class_<DeviceModel>(m, "DeviceModel", R"doc(
The identified device (paper Fig. 2(a)): m x'' + b x' + c sgn(x') = F_a(t - td) + F_h,
position quantized with resolution delta and sampled with period T.

All quantities are SI: m [kg], b [Ns/m], c [N], delta [m], T [s], td [s],
max_force [N] (0 = unlimited). Standard deviations are optional (None).

Optional plant elements (issue 14; all absent = the rigid plant above):
mode_f_hz [Hz] free-free frequency of a structural mode between the motor
side (actuator, encoder, b, c) and the handle side (the hand), mode_zeta its
damping ratio, mode_mass_ratio = handle mass / total mass m in (0, 1);
amp_bw_hz [Hz] first-order amplifier lag (0 = none); c_static [N] breakaway
friction >= c (None = c); enc_jitter_counts [counts] Gaussian encoder noise
sigma before the quantizer (0 = none).
Construction validates; a bad field raises ValueError naming it.)doc")
      .def(py::init([](double m_, double b, double c, double delta, double T, double td,
                       double max_force, std::optional<double> m_std,
                       std::optional<double> b_std, std::optional<double> c_std,
                       std::string name, std::string description, py::object provenance,
                       double mode_f_hz, double mode_zeta, double mode_mass_ratio,
                       double amp_bw_hz, std::optional<double> c_static,
                       double enc_jitter_counts) {
             DeviceModel d;
             d.m_kg = m_;
             d.b_Ns_per_m = b;
             d.c_N = c;
             d.delta_m = delta;
             d.T_s = T;
             d.td_s = td;
             d.max_force_N = max_force;
             d.m_std_kg = m_std;
             d.b_std_Ns_per_m = b_std;
             d.c_std_N = c_std;
             d.name = std::move(name);
             d.description = std::move(description);
             if (!provenance.is_none()) d.provenance = PyToJson(provenance);
             d.elements.mode_f_hz = mode_f_hz;
             d.elements.mode_zeta = mode_zeta;
             d.elements.mode_mass_ratio = mode_mass_ratio;
             d.elements.amp_bw_hz = amp_bw_hz;
             d.elements.c_static_N = c_static;
             d.elements.enc_jitter_counts = enc_jitter_counts;
             d.Validate();
             return d;
           }),
           py::kw_only(), py::arg("m"), py::arg("b"), py::arg("c"), py::arg("delta"),
           py::arg("T"), py::arg("td") = 0.0, py::arg("max_force") = 0.0,
           py::arg("m_std") = py::none(), py::arg("b_std") = py::none(),
           py::arg("c_std") = py::none(), py::arg("name") = "", py::arg("description") = "",
           py::arg("provenance") = py::none(), py::arg("mode_f_hz") = 0.0,
           py::arg("mode_zeta") = 0.0, py::arg("mode_mass_ratio") = 0.0,
           py::arg("amp_bw_hz") = 0.0, py::arg("c_static") = py::none(),
           py::arg("enc_jitter_counts") = 0.0)
      .def_readwrite("m", &DeviceModel::m_kg, "mass m [kg]")
      .def_readwrite("b", &DeviceModel::b_Ns_per_m, "viscous damping b [Ns/m]")
      .def_readwrite("c", &DeviceModel::c_N, "Coulomb friction c [N]")
      .def_readwrite("delta", &DeviceModel::delta_m, "encoder quantization [m]")
      .def_readwrite("T", &DeviceModel::T_s, "sample period [s]")
      .def_readwrite("td", &DeviceModel::td_s, "delay [s]")
      .def_readwrite("max_force", &DeviceModel::max_force_N, "actuator limit [N], 0 = none")
      .def_readwrite("m_std", &DeviceModel::m_std_kg, "1 sigma of m [kg] or None")
      .def_readwrite("b_std", &DeviceModel::b_std_Ns_per_m, "1 sigma of b [Ns/m] or None")
      .def_readwrite("c_std", &DeviceModel::c_std_N, "1 sigma of c [N] or None")
      // Plant elements (issue 14).
      .def_property(
          "mode_f_hz", [](const DeviceModel& d) { return d.elements.mode_f_hz; },
          [](DeviceModel& d, double v) { d.elements.mode_f_hz = v; },
          "structural mode free-free frequency [Hz], 0 = rigid")
      .def_property(
          "mode_zeta", [](const DeviceModel& d) { return d.elements.mode_zeta; },
          [](DeviceModel& d, double v) { d.elements.mode_zeta = v; },
          "structural mode damping ratio")
      .def_property(
          "mode_mass_ratio", [](const DeviceModel& d) { return d.elements.mode_mass_ratio; },
          [](DeviceModel& d, double v) { d.elements.mode_mass_ratio = v; },
          "handle mass / total mass, in (0, 1) with a mode")
      .def_property(
          "amp_bw_hz", [](const DeviceModel& d) { return d.elements.amp_bw_hz; },
          [](DeviceModel& d, double v) { d.elements.amp_bw_hz = v; },
          "amplifier first-order lag bandwidth [Hz], 0 = none")
      .def_property(
          "c_static", [](const DeviceModel& d) { return d.elements.c_static_N; },
          [](DeviceModel& d, std::optional<double> v) { d.elements.c_static_N = v; },
          "breakaway (static) friction [N] >= c, or None (= c)")
      .def_property(
          "enc_jitter_counts", [](const DeviceModel& d) { return d.elements.enc_jitter_counts; },
          [](DeviceModel& d, double v) { d.elements.enc_jitter_counts = v; },
          "encoder noise sigma before the quantizer [counts], 0 = none")
      .def_property(
          "element_std",
          [](const DeviceModel& d) {
            py::dict out;
            const auto put = [&](const char* k, const std::optional<double>& v) {
              if (v) out[k] = *v;
            };
            put("mode_f_hz", d.elements.mode_f_std_hz);
            put("mode_zeta", d.elements.mode_zeta_std);
            put("mode_mass_ratio", d.elements.mode_mass_ratio_std);
            put("amp_bw_hz", d.elements.amp_bw_std_hz);
            put("c_static", d.elements.c_static_std_N);
            return out;
          },
          [](DeviceModel& d, const std::map<std::string, double>& v) {
            auto& e = d.elements;
            e.mode_f_std_hz = e.mode_zeta_std = e.mode_mass_ratio_std = e.amp_bw_std_hz =
                e.c_static_std_N = std::nullopt;
            for (const auto& [k, x] : v) {
              if (k == "mode_f_hz") e.mode_f_std_hz = x;
              else if (k == "mode_zeta") e.mode_zeta_std = x;
              else if (k == "mode_mass_ratio") e.mode_mass_ratio_std = x;
              else if (k == "amp_bw_hz") e.amp_bw_std_hz = x;
              else if (k == "c_static") e.c_static_std_N = x;
              else
                throw std::invalid_argument("element_std key \"" + k +
                                            "\" is not an element parameter; use mode_f_hz, "
                                            "mode_zeta, mode_mass_ratio, amp_bw_hz or c_static");
            }
            e.Validate(d.c_N, d.delta_m);
          },
          "1 sigma of identified element parameters {name: sigma} (mode_f_hz [Hz], mode_zeta, "
          "mode_mass_ratio, amp_bw_hz [Hz], c_static [N]); only those present")
      .def_property_readonly(
          "has_elements", [](const DeviceModel& d) { return d.elements.any(); },
          "True when any plant element (mode, amplifier lag, stiction, jitter) is present")
      .def_readwrite("name", &DeviceModel::name)
      .def_readwrite("description", &DeviceModel::description)
      .def_property(
          "provenance", [](const DeviceModel& d) { return JsonToPy(d.provenance); },
          [](DeviceModel& d, py::object o) { d.provenance = PyToJson(o); })
      .def_property(
          "uncertainty",
          [](const DeviceModel& d) {
            return d.uncertainty.is_null() ? py::object(py::none()) : JsonToPy(d.uncertainty);
          },
          [](DeviceModel& d, py::object o) {
            d.uncertainty = o.is_none() ? nlohmann::json() : PyToJson(o);
            d.ValidateUncertainty();
          },
          "joint uncertainty of the identified parameters (dict: parameters, mean, std, "
          "covariance [SI units squared], method, ...) or None")
      .def("validate", &DeviceModel::Validate, "Raise ValueError naming the first bad field.")
      .def("delay_samples", &DeviceModel::DelaySamples,
           "td/T as an int; ValueError if td is not a whole number of samples.")
      .def("to_dict", [](const DeviceModel& d) { return JsonToPy(d.ToJson()); })
      .def_static(
          "from_dict",
          [](py::object o, const std::string& source) {
            return DeviceModel::FromJson(PyToJson(o, source), source);
          },
          py::arg("data"), py::arg("source") = "<dict>")
      .def_static("load", &DeviceModel::Load, py::arg("path"),
                  py::call_guard<py::gil_scoped_release>(), "Read and validate a model.json file.")
      .def("save", &DeviceModel::Save, py::arg("path"), "Write a model.json file atomically.")
      .def(py::pickle([](const DeviceModel& d) { return py::str(d.ToJson().dump()); },
                      [](py::str s) {
                        return DeviceModel::FromJson(nlohmann::json::parse(std::string(s)));
                      }))
      .def("__repr__", [](const DeviceModel& d) {
        return py::str("DeviceModel(name={!r}, m={}, b={}, c={}, delta={}, T={}, td={})")
            .format(d.name, d.m_kg, d.b_Ns_per_m, d.c_N, d.delta_m, d.T_s, d.td_s);
      });
}

const Registrar kReg(0, "model", &InitModel);

}  // namespace
}  // namespace hapticrig::bindings
