#pragma once
/// @file
/// The identified device, as crossing from C++ to Python and stored in
/// `calibration/NAME/model.json` (schema "hapticrig.device_model/1").
///
/// The model is the paper's Fig. 2(a) plant and loop timing:
///   m x'' + b x' + c sgn(x') = F_a(t - t_d) + F_h,
/// position quantized with resolution Δ and sampled with period T.
#include <cstdint>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

namespace hapticrig {

/// Opt-in elements beyond the rigid mass of Fig. 2(a) (issue 14), shared by
/// the model file and the simulated plant. All absent (the default) is the
/// rigid plant exactly. In model.json each is an optional key, written only
/// when present (mode_f_hz, mode_zeta, mode_mass_ratio, amp_bw_hz,
/// c_static_N, enc_jitter_counts), so files without them are unchanged.
struct PlantElements {
  /// Structural mode: the total mass m split into a motor side (actuator,
  /// encoder, b and c act there; mass (1 - r) m) and a handle side (the hand
  /// acts there; mass r m), joined by a spring k_m and damper b_m with
  ///   k_m = ω² μ,  b_m = 2 ζ ω μ,  μ = r (1 - r) m,  ω = 2π mode_f_hz,
  /// so mode_f_hz is the free-free undamped frequency of the two masses.
  double mode_f_hz = 0.0;        ///< mode frequency [Hz], >= 0; 0: rigid (no mode)
  double mode_zeta = 0.0;        ///< mode damping ratio ζ, >= 0 (only with a mode)
  double mode_mass_ratio = 0.0;  ///< r = handle mass / total mass, in (0, 1) with a mode
  /// Amplifier: first-order lag F_a' = 2π amp_bw_hz (u - F_a) of the applied
  /// force behind the (saturated, delayed) command u.
  double amp_bw_hz = 0.0;        ///< amplifier bandwidth [Hz], >= 0; 0: no lag
  /// Stiction (Karnopp): at rest the mass stays stuck while the net applied
  /// force is within ±c_static and breaks away above it; sliding friction is c.
  std::optional<double> c_static_N;  ///< breakaway force [N], >= c; absent: c
  /// Encoder jitter: Gaussian noise of this σ [counts] added to x/Δ before
  /// the quantizer floor(x/Δ + κ), one draw per sample.
  double enc_jitter_counts = 0.0;  ///< σ [counts], >= 0; 0: none (needs Δ > 0 when > 0)
  /// 1σ of identified element parameters (issue 14, the spread over trials),
  /// written as mode_f_hz_std, mode_zeta_std, mode_mass_ratio_std,
  /// amp_bw_hz_std, c_static_std_N when present.
  std::optional<double> mode_f_std_hz, mode_zeta_std, mode_mass_ratio_std, amp_bw_std_hz,
      c_static_std_N;

  bool has_mode() const noexcept { return mode_f_hz > 0.0; }
  bool has_amp_lag() const noexcept { return amp_bw_hz > 0.0; }
  bool has_jitter() const noexcept { return enc_jitter_counts > 0.0; }
  /// True when any element is present.
  bool any() const noexcept;
  /// Breakaway force [N]: c_static when given, else c.
  double breakaway_N(double c_N) const noexcept { return c_static_N ? *c_static_N : c_N; }
  /// Throws std::invalid_argument naming the bad key, its value and the fix,
  /// e.g. "mode_mass_ratio must be in (0, 1) (handle mass / total mass), got 1.2".
  void Validate(double c_N, double delta_m) const;
};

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

  /// Joint uncertainty of the identified parameters (null: none recorded):
  /// {"parameters": ["m_kg", "b_Ns_per_m", "c_N"(, "td_s")], "mean": [..],
  ///  "std": [..], "covariance": [[..]] (row per parameter, SI units squared),
  ///  "method": "..", optional "trial_estimates": [[..], ..] and other members.}
  /// Validated by ValidateUncertainty; carried through ToJson/FromJson unchanged.
  nlohmann::json uncertainty;

  PlantElements elements;  ///< opt-in plant elements (default: none, the rigid plant)

  std::string name;         ///< short name, e.g. "phantom"
  std::string description;  ///< one line for humans
  nlohmann::json provenance = nlohmann::json::object();  ///< who/when/how (free form)

  /// Throws std::invalid_argument naming the first bad field, its value and unit.
  void Validate() const;
  /// Throws std::invalid_argument if `uncertainty` is present but malformed: the
  /// parameter names, the lengths of mean/std, a square symmetric covariance with
  /// finite entries and a non-negative diagonal.
  void ValidateUncertainty() const;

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
