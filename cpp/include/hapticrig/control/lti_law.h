#pragma once
/// @file
/// A general causal LTI virtual environment: a cascade of sections
///
///   Q(z) = Π_s N_s(z^-1) / D_s(z^-1),   N_s = Σ b_j z^-j,  D_s = Σ a_j z^-j,
///
/// each run in transposed direct form II, F_a,i = -(q * x̂)_i. A single
/// section is a transfer function in z^-1; second-order sections
/// [b0 b1 b2 a0 a1 a2] give a biquad cascade. Input x̂_i [m], output F_a,i [N].
#include <vector>

#include "hapticrig/control/linear_law.h"

namespace hapticrig {

class LtiLaw final : public LinearLaw {
 public:
  struct Section {
    std::vector<double> num;  ///< b_0..b_p [N/m]
    std::vector<double> den;  ///< a_0..a_q, a_0 != 0 (normalized internally)
  };

  /// Throws std::invalid_argument for an empty or non-finite coefficient
  /// list, a_0 = 0, or no sections.
  explicit LtiLaw(std::vector<Section> sections);
  /// Q(z) = num(z^-1)/den(z^-1).
  static LtiLaw FromTransferFunction(std::vector<double> num, std::vector<double> den);
  /// Rows [b0, b1, b2, a0, a1, a2] of second-order sections.
  static LtiLaw FromSecondOrderSections(const std::vector<std::vector<double>>& sos);

  double Update(double x_hat_m) noexcept override;
  void Reset() noexcept override;
  std::unique_ptr<LinearLaw> Clone() const override;

  const std::vector<Section>& sections() const noexcept { return sections_; }

 private:
  std::vector<Section> sections_;       // normalized: den[0] = 1, num/den padded to one order
  std::vector<std::vector<double>> state_;
};

}  // namespace hapticrig
