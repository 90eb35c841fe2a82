#include "hapticrig/control/lti_law.h"

#include <algorithm>
#include <cmath>

#include "hapticrig/common/check.h"

namespace hapticrig {

LtiLaw::LtiLaw(std::vector<Section> sections) : sections_(std::move(sections)) {
  if (sections_.empty()) ThrowInvalid("an LTI law needs at least one section");
  for (std::size_t s = 0; s < sections_.size(); ++s) {
    auto& sec = sections_[s];
    if (sec.num.empty() || sec.den.empty()) {
      ThrowInvalid("LTI section ", s, ": numerator and denominator must be non-empty");
    }
    for (std::size_t j = 0; j < sec.num.size(); ++j) {
      if (!std::isfinite(sec.num[j])) {
        ThrowInvalid("LTI section ", s, ": numerator coefficient b", j, " must be finite, got ",
                     sec.num[j]);
      }
    }
    for (std::size_t j = 0; j < sec.den.size(); ++j) {
      if (!std::isfinite(sec.den[j])) {
        ThrowInvalid("LTI section ", s, ": denominator coefficient a", j, " must be finite, got ",
                     sec.den[j]);
      }
    }
    const double a0 = sec.den[0];
    if (a0 == 0.0) {
      ThrowInvalid("LTI section ", s, ": leading denominator coefficient a0 must be non-zero "
                   "(the law must be causal), got 0");
    }
    const std::size_t order = std::max(sec.num.size(), sec.den.size());
    sec.num.resize(order, 0.0);
    sec.den.resize(order, 0.0);
    for (auto& b : sec.num) b /= a0;
    for (auto& a : sec.den) a /= a0;
    state_.emplace_back(order, 0.0);  // one spare slot keeps the loop branch-free
  }
}

LtiLaw LtiLaw::FromTransferFunction(std::vector<double> num, std::vector<double> den) {
  return LtiLaw({Section{std::move(num), std::move(den)}});
}

LtiLaw LtiLaw::FromSecondOrderSections(const std::vector<std::vector<double>>& sos) {
  std::vector<Section> sections;
  for (std::size_t s = 0; s < sos.size(); ++s) {
    if (sos[s].size() != 6) {
      ThrowInvalid("second-order section ", s, " must have 6 coefficients [b0 b1 b2 a0 a1 a2], got ",
                   sos[s].size());
    }
    sections.push_back(Section{{sos[s][0], sos[s][1], sos[s][2]}, {sos[s][3], sos[s][4], sos[s][5]}});
  }
  return LtiLaw(std::move(sections));
}

double LtiLaw::Update(double x_hat_m) noexcept {
  double in = x_hat_m;
  for (std::size_t s = 0; s < sections_.size(); ++s) {
    const auto& b = sections_[s].num;
    const auto& a = sections_[s].den;
    auto& w = state_[s];
    const std::size_t order = b.size();
    // Transposed direct form II: y = b0 x + w0; w_j = b_{j+1} x - a_{j+1} y + w_{j+1}.
    const double y = b[0] * in + w[0];
    for (std::size_t j = 0; j + 1 < order; ++j) {
      w[j] = b[j + 1] * in - a[j + 1] * y + w[j + 1];
    }
    w[order - 1] = 0.0;
    in = y;
  }
  return 0.0 - in;  // not -in: no -0 force at rest
}

void LtiLaw::Reset() noexcept {
  for (auto& w : state_) std::fill(w.begin(), w.end(), 0.0);
}

std::unique_ptr<LinearLaw> LtiLaw::Clone() const { return std::make_unique<LtiLaw>(*this); }

}  // namespace hapticrig
