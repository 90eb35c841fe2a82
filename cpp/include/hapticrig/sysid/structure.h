#pragma once
/// @file
/// Which plant elements beyond the rigid mass a fit includes (issue 14), and
/// their parameters. The elements are those of the simulated plant and the
/// model file (model/device_model.h, PlantElements):
///   amp_lag:  F_a' = 2π amp_bw_hz (u - F_a), the applied force lags the command;
///   mode:     the total mass m split into a motor side (1 - r) m (actuator,
///             encoder, b and c act there) and a handle side r m joined by
///             k_m = ω² μ, b_m = 2 ζ ω μ, μ = r (1 - r) m, ω = 2π mode_f_hz;
///   stiction: breakaway friction c_static >= c (Karnopp in the plant; in the
///             fit a Stribeck term, see structured_model.h).
/// The fit of each is in structured_model.h; the choice between them is
/// SelectStructure (select_structure.h).
#include <string>
#include <vector>

namespace hapticrig::sysid {

struct ModelStructure {
  bool amp_lag = false;  ///< first-order amplifier lag
  bool mode = false;     ///< structural mode between motor and handle
  bool stiction = false; ///< breakaway friction above the sliding level

  bool rigid() const noexcept { return !amp_lag && !mode && !stiction; }
  /// Number of element parameters (mode: f, ζ, r; lag: bandwidth; stiction: c_static).
  int num_element_parameters() const noexcept {
    return (mode ? 3 : 0) + (amp_lag ? 1 : 0) + (stiction ? 1 : 0);
  }
  /// The elements kept, in a fixed order: "amp_lag", "mode", "stiction".
  std::vector<std::string> Elements() const;
  /// "rigid", or the elements joined by '+' ("mode", "amp_lag+mode", ...).
  std::string Name() const;
  /// Parses Name()'s forms ("rigid", "mode", "mode+amp_lag", ...); anything
  /// else throws std::invalid_argument naming the element and the choices.
  static ModelStructure FromString(const std::string& name);
  bool operator==(const ModelStructure& o) const noexcept {
    return amp_lag == o.amp_lag && mode == o.mode && stiction == o.stiction;
  }
};

/// Element parameters in SI units (0 where the element is absent).
struct ElementParameters {
  double mode_f_hz = 0.0;        ///< mode free-free frequency [Hz]
  double mode_zeta = 0.0;        ///< mode damping ratio
  double mode_mass_ratio = 0.0;  ///< handle mass / total mass
  double amp_bw_hz = 0.0;        ///< amplifier bandwidth [Hz]
  double c_static_N = 0.0;       ///< breakaway friction [N] (0: absent, = c)
};

}  // namespace hapticrig::sysid
