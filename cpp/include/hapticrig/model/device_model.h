#pragma once
/// @file
/// The identified device, as crossing from C++ to Python and stored in
/// `calibration/NAME/model.json` (schema "hapticrig.device_model/1").
///
/// The model is the paper's Fig. 2(a) plant and loop timing:
///   m x'' + b x' + c sgn(x') = F_a(t - t_d) + F_h,
/// position quantized with resolution Δ and sampled with period T.
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

namespace hapticrig {

struct DeviceModel {
  double m_kg = 0.0;          ///< moving mass m [kg], > 0
  double b_Ns_per_m = 0.0;    ///< viscous damping b [N s/m], >= 0
  double c_N = 0.0;           ///< Coulomb friction c [N], >= 0
  double delta_m = 0.0;       ///< encoder quantization Δ [m], >= 0 (0: ideal sensor)
  double T_s = 0.001;         ///< sample period T [s], > 0
  double td_s = 0.0;          ///< actuator/transport delay t_d [s], >= 0
  double max_force_N = 0.0;   ///< actuator saturation [N]; 0 means unlimited

  std::optional<double> m_std_kg;        ///< 1σ of m [kg], when identified
  std::optional<double> b_std_Ns_per_m;  ///< 1σ of b [N s/m]
  std::optional<double> c_std_N;         ///< 1σ of c [N]

  std::string name;         ///< short name, e.g. "phantom"
  std::string description;  ///< one line for humans
  nlohmann::json provenance = nlohmann::json::object();  ///< who/when/how (free form)

  /// Throws std::invalid_argument naming the first bad field, its value and unit.
  void Validate() const;

  /// Delay in whole samples, t_d / T. Throws if t_d is not a whole number of
  /// samples (to 1e-9 relative) since the discrete analysis needs k integer.
  int DelaySamples() const;

  nlohmann::json ToJson() const;
  /// Parses and validates. `source` names the file in error messages.
  static DeviceModel FromJson(const nlohmann::json& j, const std::string& source = "<json>");
  static DeviceModel Load(const std::string& path);
  void Save(const std::string& path) const;
};

}  // namespace hapticrig
