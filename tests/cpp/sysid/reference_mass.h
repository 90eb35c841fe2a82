#pragma once
// An independent reference device for the identification tests: a mass with
// viscous damping and sticking Coulomb friction,
//   m x'' + b x' + c sgn(x') = F_{k-d} + w_k   on [t_k, t_{k+1}),
// integrated exactly per sample (closed-form exponential solution between
// friction events; the mass sticks at v = 0 while |F + w| <= c). w_k is white
// Gaussian actuator noise the fit is not told about, d an integer delay.
// The encoder rounds to the nearest count; optional glitches replace a
// fraction of the reported samples by ±glitch_counts.
//
// It implements the Device interface so that RunExcitation drives it exactly
// as it drives the simulated and real devices.
#include <cmath>
#include <cstdint>
#include <deque>
#include <random>
#include <string>

#include "hapticrig/device/device.h"

namespace hapticrig::test {

struct ReferenceMassParameters {
  double m_kg = 0.094;
  double b_Ns_per_m = 0.10;
  double c_N = 0.11;
  double delta_m = 52.5e-6;
  double period_s = 0.001;
  double force_noise_N = 0.0;
  int delay_samples = 0;
  double glitch_fraction = 0.0;
  int glitch_counts = 20;
  std::uint64_t seed = 7;
};

class ReferenceMassDevice : public Device {
 public:
  explicit ReferenceMassDevice(const ReferenceMassParameters& p)
      : p_(p), rng_(p.seed), delay_line_(p.delay_samples, 0.0) {}

  DeviceInfo Info() const override {
    DeviceInfo i;
    i.uri = "test://reference-mass";
    i.kind = "sim";
    i.name = "reference frictional mass (exact integration)";
    i.delta_m = p_.delta_m;
    i.counts_per_m = p_.delta_m > 0.0 ? 1.0 / p_.delta_m : 0.0;
    i.period_s = p_.period_s;
    return i;
  }

  double true_position_m() const { return x_; }
  double true_velocity_m_s() const { return v_; }

  /// Exact step of the frictional mass over `t` with constant force f.
  static void Step(double m, double b, double c, double f, double t, double* x, double* v) {
    double remaining = t;
    for (int guard = 0; guard < 4 && remaining > 0.0; ++guard) {
      double s;
      if (*v == 0.0) {
        if (std::abs(f) <= c) return;  // stuck for the rest of the interval
        s = f > 0.0 ? 1.0 : -1.0;
      } else {
        s = *v > 0.0 ? 1.0 : -1.0;
      }
      const double g = f - c * s;  // net constant force while sliding in direction s
      double t_zero = -1.0;        // time at which v reaches 0, if it does
      if (b > 0.0) {
        const double v_inf = g / b, tau = m / b;
        if (v_inf * s < 0.0) t_zero = tau * std::log1p(-*v / v_inf);
        const double h = (t_zero >= 0.0 && t_zero < remaining) ? t_zero : remaining;
        const double decay = -std::expm1(-h / tau);  // 1 - e^{-h/τ}
        *x += v_inf * h + (*v - v_inf) * tau * decay;
        *v = v_inf + (*v - v_inf) * (1.0 - decay);
        if (h == t_zero) *v = 0.0;
        remaining -= h;
      } else {
        const double a = g / m;
        if (a * s < 0.0) t_zero = -*v / a;
        const double h = (t_zero >= 0.0 && t_zero < remaining) ? t_zero : remaining;
        *x += *v * h + 0.5 * a * h * h;
        *v = (h == t_zero) ? 0.0 : *v + a * h;
        remaining -= h;
      }
    }
  }

 protected:
  void DoConfigure() override {}
  IoStatus DoRead(DeviceSample* out) noexcept override {
    if (started_) {
      double f = force_;
      if (p_.delay_samples > 0) {
        delay_line_.push_back(force_);
        f = delay_line_.front();
        delay_line_.pop_front();
      }
      if (p_.force_noise_N > 0.0) f += p_.force_noise_N * normal_(rng_);
      Step(p_.m_kg, p_.b_Ns_per_m, p_.c_N, f, p_.period_s, &x_, &v_);
      ++tick_;
    }
    started_ = true;
    std::int64_t counts = 0;
    double pos = x_;
    if (p_.delta_m > 0.0) {
      counts = static_cast<std::int64_t>(std::floor(x_ / p_.delta_m + 0.5));
      if (p_.glitch_fraction > 0.0 && uniform_(rng_) < p_.glitch_fraction) {
        counts += uniform_(rng_) < 0.5 ? -p_.glitch_counts : p_.glitch_counts;
      }
      pos = counts * p_.delta_m;
    }
    out->encoder_counts = counts;
    out->position_m = pos;
    out->device_time_us = static_cast<std::int64_t>(std::llround(tick_ * p_.period_s * 1e6));
    out->sequence = static_cast<std::uint32_t>(tick_);
    return IoStatus::kOk;
  }
  IoStatus DoWrite(double force_N) noexcept override {
    force_ = force_N;
    return IoStatus::kOk;
  }

 private:
  ReferenceMassParameters p_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  std::deque<double> delay_line_;
  double x_ = 0.0, v_ = 0.0, force_ = 0.0;
  std::int64_t tick_ = 0;
  bool started_ = false;
};

}  // namespace hapticrig::test
