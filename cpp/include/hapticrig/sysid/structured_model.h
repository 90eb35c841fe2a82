#pragma once
/// @file
/// The model a structured fit simulates in its residual (issue 14): one
/// shooting segment of the plant with the elements of a ModelStructure,
/// templated so that Ceres autodiff runs it on Jets.
///
/// State z = (x1, v1, d, d', F_a): motor-side position and velocity (the
/// encoder reads x1), the mode's deflection d = x2 - x1 of the handle from
/// the motor side and its rate, and the amplifier output F_a. With
/// m1 = (1 - r) m, m2 = r m, k_m/m1 = ω² r, b_m/m1 = 2ζω r, k_m/m2 = ω²(1 - r),
/// b_m/m2 = 2ζω(1 - r) (structure.h):
///   x1' = v1
///   v1' = (F_in + g - b v1 + k_m d + b_m d') / m1
///   d'' = -(k_m d + b_m d') / m2 - v1'
///   F_a' = 2π bw (u - F_a)                      (amplifier lag)
/// with F_in = F_a under an amplifier lag, else the (delayed, held) command
/// u; without a mode m1 = m and d, d' are absent (their rows are zero);
/// without a lag the F_a row is zero.
///
/// Friction g acts on the motor side:
///   g(v) = -tanh(v/ε) (c + (c_s - c) exp(-(v/v_s)²)),  v_s = stribeck_factor · ε,
/// the Coulomb level c smoothed as in output_error_model.h plus, with
/// stiction, a Stribeck term that raises the force near rest to c_s: the
/// smooth stand-in for the plant's Karnopp breakaway c_static (a smoothed
/// model has no exact stick; near v = 0 it holds like a stiff damper of
/// slope c_s/ε and lets go once the net force exceeds about c_s).
///
/// Discretization. The linear part (all but g) is integrated exactly over a
/// substep h = T/S by its ZOH map [Φ Γ] = expm([[A, B], [0, 0]] h) (the
/// plant's own discretization, computed here by scaling and squaring of a
/// Taylor series so that it runs on Jets); g enters as a held input
/// averaged by one predictor-corrector pass (Heun):
///   z_p = Φ z + Γ_u u + Γ_g g(v1),   z <- Φ z + Γ_u u + Γ_g (g(v1) + g(v1_p))/2.
/// Linearized about v = 0 the friction is v1' = -k v1, k = c/(m1 ε), and the
/// pass has the factor 1 - hk + (hk)²/2, stable for ε > c h/(2 m1), the same
/// limit as the rigid model's (with m1 in place of m).
///
/// Input timing (a known delay τ = n + φ samples) is that of
/// output_error_model.h: the substep straddling t_k + φT sees the
/// time-weighted blend of F_{k-n-1} and F_{k-n}.
///
/// Parameter blocks: θ = (m, b, c); elements e = (f [Hz], ζ, r, bw [Hz],
/// c_s - c [N]) of which only the structure's are free; state
/// s = (x1, v1, d, d', F_a) at the segment's first sample.
#include <cmath>
#include <memory>
#include <mutex>
#include <type_traits>

#include <Eigen/Core>
#include <ceres/jet.h>

#include "hapticrig/sysid/output_error_model.h"
#include "hapticrig/sysid/structure.h"

namespace hapticrig::sysid {

/// Number of states and of element parameters of the structured model.
inline constexpr int kStructuredStates = 5;
inline constexpr int kElementBlock = 5;

/// expm(a) by scaling and squaring of a 16-term Taylor series (the scaled
/// matrix has ∞-norm <= 1/4, so the truncation is below 1e-19 relative).
/// Only +, * and / by doubles: runs on ceres::Jet.
template <typename T, int N>
Eigen::Matrix<T, N, N> ExpmTaylor(const Eigen::Matrix<T, N, N>& a) {
  double norm = 0.0;
  for (int i = 0; i < N; ++i) {
    double row = 0.0;
    for (int j = 0; j < N; ++j) row += std::abs(ScalarPart(a(i, j)));
    norm = std::max(norm, row);
  }
  int squarings = 0;
  if (norm > 0.25) squarings = static_cast<int>(std::ceil(std::log2(norm / 0.25)));
  const T scale = T(std::ldexp(1.0, -squarings));
  const Eigen::Matrix<T, N, N> as = a * scale;
  Eigen::Matrix<T, N, N> result = Eigen::Matrix<T, N, N>::Identity();
  Eigen::Matrix<T, N, N> term = Eigen::Matrix<T, N, N>::Identity();
  for (int k = 1; k <= 16; ++k) {
    term = (term * as) * T(1.0 / k);
    result += term;
  }
  for (int s = 0; s < squarings; ++s) result = (result * result).eval();
  return result;
}

/// The ZOH maps of one substep: Φ (5x5) and the input columns Γ_u, Γ_g.
template <typename T>
struct ZohMaps {
  Eigen::Matrix<T, 5, 5> phi;
  Eigen::Matrix<T, 5, 1> gam_u, gam_g;
};

/// The maps depend only on θ and the elements, which every segment of a
/// problem shares (and, under autodiff, with the same derivative seeding:
/// θ and the elements are the first 8 Jet components of every segment), so
/// one evaluation computes them once: the cache keeps the last maps per
/// scalar type, keyed by the parameter values.
struct ZohCache {
  using Jet = ceres::Jet<double, 3 + 5 + 5>;
  std::mutex mutex;
  bool has_double = false, has_jet = false;
  double key_double[8] = {}, key_jet[8] = {};
  ZohMaps<double> maps_double;
  ZohMaps<Jet> maps_jet;
};

/// Fixed settings of a structured segment simulation.
struct StructuredSetup {
  ModelStructure structure;
  int substeps = 2;
  double period_s = 0.0;
  double epsilon_m_s = 0.0;
  double stribeck_factor = 6.0;  ///< v_s = stribeck_factor · ε (FitOptions)
  double tau_samples = 0.0;      ///< known delay [samples]
  std::shared_ptr<ZohCache> cache;  ///< shared by the segments of one problem (may be null)
};

/// Φ, Γ_u, Γ_g of one substep for θ and the elements (see the file comment).
template <typename T>
ZohMaps<T> MakeZohMaps(const T* theta, const T* elements, const StructuredSetup& s) {
  using Mat7 = Eigen::Matrix<T, 7, 7>;
  const T& m = theta[0];
  const T& b = theta[1];
  const double h = s.period_s / s.substeps;
  const ModelStructure& st = s.structure;
  const T r = st.mode ? elements[2] : T(0.0);
  const T m1 = (T(1.0) - r) * m;
  Mat7 a = Mat7::Zero();
  a(0, 1) = T(1.0);
  // Row of v1' (motor side), before the coupling terms.
  a(1, 1) = -b / m1;
  if (st.mode) {
    const T w = T(2.0 * M_PI) * elements[0];
    const T zeta = elements[1];
    const T k1 = w * w * r, c1 = T(2.0) * zeta * w * r;                       // k_m/m1, b_m/m1
    const T k2 = w * w * (T(1.0) - r), c2 = T(2.0) * zeta * w * (T(1.0) - r);  // k_m/m2, b_m/m2
    a(1, 2) = k1;
    a(1, 3) = c1;
    a(2, 3) = T(1.0);
    // d'' = -(k2 d + c2 d') - v1'
    a(3, 1) = b / m1;
    a(3, 2) = -k2 - k1;
    a(3, 3) = -c2 - c1;
  }
  // Inputs: column 5 = u (command), column 6 = g (friction).
  if (st.amp_lag) {
    const T wa = T(2.0 * M_PI) * elements[3];
    a(1, 4) = T(1.0) / m1;
    if (st.mode) a(3, 4) = -T(1.0) / m1;
    a(4, 4) = -wa;
    a(4, 5) = wa;
  } else {
    a(1, 5) = T(1.0) / m1;
    if (st.mode) a(3, 5) = -T(1.0) / m1;
  }
  a(1, 6) = T(1.0) / m1;
  if (st.mode) a(3, 6) = -T(1.0) / m1;
  const Mat7 e = ExpmTaylor<T, 7>(Mat7(a * T(h)));
  ZohMaps<T> z;
  z.phi = e.template topLeftCorner<5, 5>();
  z.gam_u = e.template block<5, 1>(0, 5);
  z.gam_g = e.template block<5, 1>(0, 6);
  return z;
}

/// MakeZohMaps through s.cache when there is one (double and the fit's Jet).
template <typename T>
ZohMaps<T> CachedZohMaps(const T* theta, const T* elements, const StructuredSetup& s) {
  constexpr bool kDouble = std::is_same_v<T, double>;
  constexpr bool kJet = std::is_same_v<T, ZohCache::Jet>;
  if constexpr (kDouble || kJet) {
    if (s.cache) {
      double key[8];
      for (int i = 0; i < 3; ++i) key[i] = ScalarPart(theta[i]);
      for (int i = 0; i < 5; ++i) key[3 + i] = ScalarPart(elements[i]);
      std::lock_guard<std::mutex> lock(s.cache->mutex);
      bool& has = kDouble ? s.cache->has_double : s.cache->has_jet;
      double* k = kDouble ? s.cache->key_double : s.cache->key_jet;
      ZohMaps<T>* maps;
      if constexpr (kDouble) {
        maps = &s.cache->maps_double;
      } else {
        maps = &s.cache->maps_jet;
      }
      if (!has || !std::equal(key, key + 8, k)) {
        *maps = MakeZohMaps(theta, elements, s);
        std::copy(key, key + 8, k);
        has = true;
      }
      return *maps;
    }
  }
  return MakeZohMaps(theta, elements, s);
}

/// Simulates one segment (see the file comment). `force` must be valid for
/// indices k0 - n - 1 .. k0 + L - 2 with n = floor(τ); `x_out` receives the L
/// motor-side positions and, if not null, `v_out` the L velocities and
/// `final_state` the 5 states at the last sample.
template <typename T>
void SimulateStructuredSegment(const T* theta, const T* elements, const T* state0,
                               const double* force, int k0, int length,
                               const StructuredSetup& s, T* x_out, T* v_out = nullptr,
                               T* final_state = nullptr) {
  using std::exp;
  using std::tanh;
  using Vec5 = Eigen::Matrix<T, 5, 1>;
  const T& c = theta[2];
  const ModelStructure& st = s.structure;
  const ZohMaps<T> zoh = CachedZohMaps(theta, elements, s);
  const Eigen::Matrix<T, 5, 5>& phi = zoh.phi;
  const Vec5& gam_u = zoh.gam_u;
  const Vec5& gam_g = zoh.gam_g;
  const T inv_eps = T(1.0 / s.epsilon_m_s);
  const T excess = st.stiction ? elements[4] : T(0.0);
  const T inv_vs = T(1.0 / (s.stribeck_factor * s.epsilon_m_s));
  const auto friction = [&](const T& v) {
    const T t = tanh(v * inv_eps);
    if (!st.stiction) return T(-c * t);
    const T q = v * inv_vs;
    return T(-t * (c + excess * exp(-q * q)));
  };
  const int n = static_cast<int>(std::floor(s.tau_samples));
  const double phi_frac = s.tau_samples - n;
  Vec5 z;
  for (int i = 0; i < 5; ++i) z(i) = state0[i];
  if (!st.mode) z(2) = z(3) = T(0.0);
  if (!st.amp_lag) z(4) = T(0.0);
  int active[5] = {0, 1, 0, 0, 0};
  int na = 2;
  if (st.mode) {
    active[na++] = 2;
    active[na++] = 3;
  }
  if (st.amp_lag) active[na++] = 4;
  x_out[0] = z(0);
  if (v_out != nullptr) v_out[0] = z(1);
  for (int i = 0; i + 1 < length; ++i) {
    const int k = k0 + i;
    const double f_now = force[k - n];
    const double f_prev = force[k - n - 1];
    for (int j = 0; j < s.substeps; ++j) {
      const double w_raw = phi_frac * s.substeps - j;
      const double u = w_raw < 0.0 ? f_now : (w_raw >= 1.0 ? f_prev : f_now + w_raw * (f_prev - f_now));
      // Only the structure's states move (the others' rows and columns are zero).
      T base[5];
      for (int a = 0; a < na; ++a) {
        const int ia = active[a];
        base[ia] = gam_u(ia) * T(u);
        for (int bb = 0; bb < na; ++bb) base[ia] += phi(ia, active[bb]) * z(active[bb]);
      }
      const T g0 = friction(z(1));
      const T g1 = friction(base[1] + gam_g(1) * g0);
      const T g = (g0 + g1) * T(0.5);
      for (int a = 0; a < na; ++a) z(active[a]) = base[active[a]] + gam_g(active[a]) * g;
    }
    x_out[i + 1] = z(0);
    if (v_out != nullptr) v_out[i + 1] = z(1);
  }
  if (final_state != nullptr) {
    for (int i = 0; i < 5; ++i) final_state[i] = z(i);
  }
}

}  // namespace hapticrig::sysid
