#include "hapticrig/control/linear_law.h"

#include <algorithm>
#include <cmath>

#include "hapticrig/common/check.h"

namespace hapticrig {

std::vector<double> LinearLaw::ImpulseResponse(std::size_t n) const {
  std::unique_ptr<LinearLaw> law = Clone();
  law->Reset();
  std::vector<double> q(n);
  for (std::size_t i = 0; i < n; ++i) q[i] = -law->Update(i == 0 ? 1.0 : 0.0);
  return q;
}

VelocityFilter::VelocityFilter(double T_s, double f0_Hz, int n) {
  CheckPositive(T_s, "sample period T", "s");
  if (n < 0 || n > kMaxOrder) {
    ThrowInvalid("low-pass filter order n must be in [0, ", kMaxOrder, "], got ", n);
  }
  if (n > 0) CheckPositive(f0_Hz, "low-pass cut-off f0", "Hz");
  inv_T_ = 1.0 / T_s;
  T_ = T_s;
  n_ = n;
  a_ = n > 0 ? std::exp(-2.0 * M_PI * f0_Hz * T_s) : 0.0;
  one_minus_a_ = n > 0 ? -std::expm1(-2.0 * M_PI * f0_Hz * T_s) : 1.0;
}

void VelocityFilter::Retune(double f0_Hz, int n) noexcept {
  const double last = n_ > 0 ? y_[n_ - 1] : 0.0;
  for (int j = n_; j < n; ++j) y_[j] = last;
  n_ = n;
  a_ = n > 0 ? std::exp(-2.0 * M_PI * f0_Hz * T_) : 0.0;
  one_minus_a_ = n > 0 ? -std::expm1(-2.0 * M_PI * f0_Hz * T_) : 1.0;
}

void VelocityFilter::Reset() noexcept {
  x_prev_ = 0.0;
  std::fill(std::begin(y_), std::end(y_), 0.0);
}

DelayLine::DelayLine(int k) {
  if (k < 0 || k > 1000000) ThrowInvalid("software delay k must be in [0, 1000000] samples, got ", k);
  k_ = k;
  buf_.assign(static_cast<std::size_t>(k) + 1, 0.0);
}

void DelayLine::Reset() noexcept {
  std::fill(buf_.begin(), buf_.end(), 0.0);
  head_ = 0;
}

}  // namespace hapticrig
