#pragma once
/// @file
/// Linear time-invariant virtual environments and the pieces they share.
///
/// A linear law renders F_a(z) = -Q(z) X̂(z) (sign convention of
/// control_law.h); ImpulseResponse(n) returns q(0..n-1) of Q(z) computed by
/// running the law's own Update on a unit impulse from rest, so the analysis
/// and the simulator share one definition.
#include <cstddef>
#include <memory>
#include <vector>

#include "hapticrig/control/control_law.h"

namespace hapticrig {

class LinearLaw : public ControlLaw {
 public:
  /// A copy of this law with the same parameters and state.
  virtual std::unique_ptr<LinearLaw> Clone() const = 0;
  /// q(0..n-1) of Q(z): minus the output of a fresh copy driven by x̂ = δ_i [m].
  std::vector<double> ImpulseResponse(std::size_t n) const;
};

/// The velocity estimate v̂ = H(z)^n D(z) x̂ of Eqs. (2)-(3):
///   D(z) = (z - 1)/(T z),   H(z) = (1 - a) z/(z - a),   a = exp(-2π f0 T).
/// n = 0 is the bare backward difference. Zero initial state.
class VelocityFilter {
 public:
  static constexpr int kMaxOrder = 16;
  /// Throws std::invalid_argument for T <= 0, n outside [0, 16] or f0 <= 0 with n > 0.
  VelocityFilter(double T_s, double f0_Hz, int n);
  /// One sample: x̂_i [m] in, v̂_i [m/s] out.
  double Update(double x_hat_m) noexcept {
    double in = (x_hat_m - x_prev_) * inv_T_;
    x_prev_ = x_hat_m;
    for (int j = 0; j < n_; ++j) {
      y_[j] = a_ * y_[j] + one_minus_a_ * in;
      in = y_[j];
    }
    return in;
  }
  void Reset() noexcept;
  /// New cut-off f0 [Hz] and order n between two samples: the states of the
  /// stages kept carry over; stages added start at the output of the last
  /// kept one (0 when there was none). Caller guarantees n in [0, 16] and
  /// f0 > 0 when n > 0.
  void Retune(double f0_Hz, int n) noexcept;
  /// Zero states with x_prev = x_prev_m [m] (the first velocity is then the
  /// step from it, not from 0).
  void Restart(double x_prev_m) noexcept {
    Reset();
    x_prev_ = x_prev_m;
  }
  double pole() const noexcept { return a_; }
  int order() const noexcept { return n_; }

 private:
  double inv_T_ = 0, a_ = 0, one_minus_a_ = 1;
  double T_ = 0;
  int n_ = 0;
  double x_prev_ = 0;
  double y_[kMaxOrder] = {};
};

/// Pure delay z^-k of a scalar signal, zero initial state.
class DelayLine {
 public:
  /// Throws std::invalid_argument for k outside [0, 1000000].
  explicit DelayLine(int k);
  /// Pushes u_i and returns u_{i-k} (0 before the first k samples).
  double Push(double u) noexcept {
    if (k_ == 0) return u;
    buf_[head_] = u;
    head_ = head_ + 1 == buf_.size() ? 0 : head_ + 1;
    return buf_[head_];
  }
  void Reset() noexcept;
  int samples() const noexcept { return k_; }

 private:
  int k_ = 0;
  std::vector<double> buf_;
  std::size_t head_ = 0;
};

}  // namespace hapticrig
