#pragma once
/// @file
/// The model the identification fits: one shooting segment of the paper's
/// Fig. 2(a) plant, with Coulomb friction smoothed so that it can be
/// differentiated (Ceres autodiff runs this code on Jets).
///
///   m x'' + b x' + c tanh(x'/ε) = F(t - t_d)
///
/// Inputs:  θ = (m [kg], b [N s/m], c [N]); τ = t_d / T [samples], τ >= 0;
///          the segment's initial state s = (x0 [m], v0 [m/s]) at sample k0;
///          the commanded force record F_k [N], held (ZOH) over [t_k, t_k + T).
/// Output:  x̂_k for k = k0 .. k0 + L - 1, the model position at the samples.
///
/// Input timing. With τ = n + φ (n integer, 0 <= φ < 1), the force acting on
/// [t_k, t_k + φT) is F_{k-n-1} and on [t_k + φT, t_k + T) it is F_{k-n}.
/// Each sample interval is integrated in S substeps of h = T/S; the substep
/// that straddles t_k + φT sees the time-weighted blend of the two forces, so
/// x̂ is continuous and piecewise smooth in τ.
///
/// Integration. Per substep, Heun's method (explicit trapezoid) with
///   a(v) = (u - b v - c tanh(v/ε)) / m,  a0 = a(v),  a1 = a(v + h a0),
///   x <- x + v h + (2 a0 + a1) h²/6,     v <- v + (a0 + a1) h/2,
/// which is exact for a constant acceleration (the ZOH force on a mass) and
/// second order in h for the velocity-dependent forces. Linearised about
/// v = 0 the friction is v' = -k v with k = c/(m ε); Heun's factor
/// 1 - z + z²/2 (z = h k) lies in (0, 1) for 0 < z < 2, so the smoothed
/// friction is stable and does not chatter when ε > c h / (2 m), the
/// explicit-integration stability limit; the fit chooses ε a margin above it.
/// The smoothing itself biases the fit (the friction is below c for
/// |v| < ~2ε): keep ε small, i.e. use substeps rather than a large margin.
#include <cmath>
#include <type_traits>

namespace hapticrig::sysid {

/// The value part of a double or of a ceres::Jet (whose value member is `a`).
template <typename T>
double ScalarPart(const T& v) {
  if constexpr (std::is_same_v<T, double>) {
    return v;
  } else {
    return v.a;
  }
}

/// Simulates one segment; see the file comment for the equations.
/// `force` must be valid for indices k0 - n - 1 .. k0 + L - 2 with
/// n = floor(τ); `x_out` receives L positions and, if not null, `v_out` the
/// L velocities.
template <typename T>
void SimulateSegment(const T* theta, const T& tau_samples, const T* state0, const double* force,
                     int k0, int length, int substeps, double period_s, double epsilon_m_s,
                     T* x_out, T* v_out = nullptr) {
  using std::tanh;
  const T& m = theta[0];
  const T& b = theta[1];
  const T& c = theta[2];
  const double h = period_s / substeps;
  const T inv_m = T(1.0) / m;
  const T inv_eps = T(1.0 / epsilon_m_s);
  // Integer and fractional parts of the delay; floor is taken on the value so
  // that φ keeps its derivative.
  const int n = static_cast<int>(std::floor(ScalarPart(tau_samples)));
  const T phi = tau_samples - T(static_cast<double>(n));
  T x = state0[0];
  T v = state0[1];
  x_out[0] = x;
  if (v_out != nullptr) v_out[0] = v;
  for (int i = 0; i + 1 < length; ++i) {
    const int k = k0 + i;
    const double f_now = force[k - n];
    const double f_prev = force[k - n - 1];
    for (int j = 0; j < substeps; ++j) {
      // Fraction of this substep still seeing the previous force.
      const T w_raw = phi * T(static_cast<double>(substeps)) - T(static_cast<double>(j));
      T u;
      // At φ = 0 exactly the first substep takes the blend branch, so the
      // derivative in τ is the one-sided (increasing τ) one, not zero.
      if (ScalarPart(w_raw) < 0.0) {
        u = T(f_now);
      } else if (ScalarPart(w_raw) >= 1.0) {
        u = T(f_prev);
      } else {
        u = T(f_now) + w_raw * T(f_prev - f_now);
      }
      const T a0 = (u - b * v - c * tanh(v * inv_eps)) * inv_m;
      const T v_pred = v + a0 * h;
      const T a1 = (u - b * v_pred - c * tanh(v_pred * inv_eps)) * inv_m;
      x = x + v * h + (a0 * 2.0 + a1) * (h * h / 6.0);
      v = v + (a0 + a1) * (0.5 * h);
    }
    x_out[i + 1] = x;
    if (v_out != nullptr) v_out[i + 1] = v;
  }
}

}  // namespace hapticrig::sysid
