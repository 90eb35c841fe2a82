#include "hapticrig/plant/plant.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <unsupported/Eigen/MatrixFunctions>

#include "hapticrig/common/check.h"

namespace hapticrig {

namespace {

// φ1(z) = (e^z - 1)/z and φ2(z) = (e^z - 1 - z)/z², accurate for all z <= 0.
double Phi1(double z) noexcept {
  if (z == 0.0) return 1.0;
  return std::expm1(z) / z;
}

// 1/n for the Taylor series below (multiplications instead of divisions).
struct Reciprocals {
  double v[64];
  constexpr Reciprocals() : v() {
    for (int i = 1; i < 64; ++i) v[i] = 1.0 / i;
  }
};
constexpr Reciprocals kInv;

// φ1(z) and φ2(z) together; Taylor series (no transcendental call) for |z| < 0.1.
void Phi12(double z, double* p1, double* p2) noexcept {
  if (std::abs(z) < 0.1) {
    double t1 = 1.0, t2 = 0.5, s1 = 1.0, s2 = 0.5;
    for (int j = 1; j < 20; ++j) {
      t1 *= z * kInv.v[j + 1];
      t2 *= z * kInv.v[j + 2];
      s1 += t1;
      s2 += t2;
      if (std::abs(t1) < 1e-17) break;
    }
    *p1 = s1;
    *p2 = s2;
    return;
  }
  const double em1 = std::expm1(z);
  *p1 = em1 / z;
  *p2 = (em1 - z) / (z * z);
}

// log1p(z)/z for z >= 0; Taylor series Σ (-z)^j/(j+1) for z < 0.1.
double Log1pOverZ(double z) noexcept {
  if (z < 0.1) {
    double term = 1.0, sum = 1.0;
    for (int j = 1; j < 40; ++j) {
      term *= -z;
      const double add = term * kInv.v[j + 1];
      sum += add;
      if (std::abs(add) < 1e-17) break;
    }
    return sum;
  }
  return std::log1p(z) / z;
}

double Sign(double v) noexcept { return v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0); }

constexpr int kMaxEventsPerInterval = 64;

// y(t) = expm(M t) y0 on [0, h] as its Taylor series Σ c_k t^k, c_k = M^k y0 / k!,
// summed until every component's terms fall below 1e-17 of its largest: on
// the general path h is at most π/(4 |λ|max), so the terms decay from the
// start and each trial point of an event search costs one Horner sweep
// instead of a matrix exponential.
class TaylorSeries {
 public:
  static constexpr int kRows = 8, kMaxTerms = 60;
  using Col = Eigen::Matrix<double, kRows, 1>;

  template <typename Mat>
  void Build(const Mat& m, const Col& y0, double h) noexcept {
    c_.col(0) = y0;
    n_ = 1;
    Col term = y0, mag = y0.cwiseAbs();
    double hk = 1.0;
    int small = 0;
    for (int k = 1; k < kMaxTerms; ++k) {
      term = (m * term) * kInv.v[k];
      c_.col(k) = term;
      n_ = k + 1;
      hk *= h;
      const Col contrib = term.cwiseAbs() * hk;
      mag = mag.cwiseMax(contrib);
      if ((contrib.array() <= 1e-17 * mag.array()).all()) {
        if (++small == 2) break;
      } else {
        small = 0;
      }
    }
  }
  Col At(double t) const noexcept {
    Col y = c_.col(n_ - 1);
    for (int k = n_ - 2; k >= 0; --k) y = y * t + c_.col(k);
    return y;
  }

 private:
  Eigen::Matrix<double, kRows, kMaxTerms> c_;
  int n_ = 0;
};

// Illinois (modified regula falsi) on (0, tb]: f(0+) = fa is on the "a" side,
// f(tb) = fb on the "b" side; returns the end of the final bracket on the b
// side. The a side is f > 0, or f >= 0 when kZeroIsA.
template <bool kZeroIsA, typename F>
double IllinoisRoot(const F& f, double fa, double tb, double fb, double tol) noexcept {
  double ta = 0.0;
  int side = 0;
  for (int it = 0; it < 200 && tb - ta > tol; ++it) {
    double tc = (ta * fb - tb * fa) / (fb - fa);
    if (!(tc > ta && tc < tb)) tc = 0.5 * (ta + tb);
    const double fc = f(tc);
    if (kZeroIsA ? fc >= 0.0 : fc > 0.0) {
      ta = tc;
      fa = fc;
      if (side == -1) fb *= 0.5;
      side = -1;
    } else {
      tb = tc;
      fb = fc;
      if (side == 1) fa *= 0.5;
      side = 1;
    }
  }
  return tb;
}

}  // namespace

bool HumanCoupling::present() const {
  return m_h_kg > 0.0 || b_h_Ns_per_m > 0.0 || k_h_N_per_m > 0.0 || force_N != 0.0 ||
         !force_schedule_N.empty();
}

void HumanCoupling::Validate() const {
  CheckNonNegative(m_h_kg, "hand mass m_h", "kg");
  CheckNonNegative(b_h_Ns_per_m, "hand damping b_h", "Ns/m");
  CheckNonNegative(k_h_N_per_m, "hand stiffness k_h", "N/m");
  if (!std::isfinite(hand_position_m)) {
    ThrowInvalid("hand position must be finite, got ", hand_position_m, " m");
  }
  if (!std::isfinite(force_N)) ThrowInvalid("human force must be finite, got ", force_N, " N");
  for (std::size_t i = 0; i < force_schedule_N.size(); ++i) {
    if (!std::isfinite(force_schedule_N[i])) {
      ThrowInvalid("human force schedule entry ", i, " must be finite, got ",
                   force_schedule_N[i], " N");
    }
  }
}

PlantParameters PlantParameters::FromModel(const DeviceModel& model) {
  model.Validate();
  PlantParameters p;
  p.m_kg = model.m_kg;
  p.b_Ns_per_m = model.b_Ns_per_m;
  p.c_N = model.c_N;
  p.delta_m = model.delta_m;
  p.T_s = model.T_s;
  p.td_s = model.td_s;
  p.max_force_N = model.max_force_N;
  p.elements = model.elements;
  return p;
}

void PlantParameters::Validate() const {
  CheckPositive(m_kg, "mass m", "kg");
  CheckNonNegative(b_Ns_per_m, "viscous damping b", "Ns/m");
  CheckNonNegative(c_N, "Coulomb friction c", "N");
  CheckNonNegative(delta_m, "quantization delta", "m");
  if (!(kappa >= 0.0 && kappa <= 1.0)) {
    ThrowInvalid("encoder initialization kappa must be in [0, 1] (Fig. 3), got ", kappa);
  }
  CheckPositive(T_s, "sample period T", "s");
  CheckNonNegative(td_s, "delay td", "s");
  if (td_s / T_s > 1e6) {
    ThrowInvalid("delay td = ", td_s, " s is more than 1e6 sample periods of T = ", T_s, " s");
  }
  CheckNonNegative(max_force_N, "max_force", "N");
  if (!std::isfinite(x0_m)) ThrowInvalid("initial position x0 must be finite, got ", x0_m, " m");
  if (!std::isfinite(v0_m_s)) {
    ThrowInvalid("initial velocity v0 must be finite, got ", v0_m_s, " m/s");
  }
  human.Validate();
  elements.Validate(c_N, delta_m);
}

void PlantOptions::Validate() const {
  if (event_substeps < 1 || event_substeps > 1000000) {
    ThrowInvalid("event_substeps must be in [1, 1000000], got ", event_substeps);
  }
  CheckNonNegative(event_tolerance_s, "event_tolerance_s", "s");
}

std::int64_t QuantizePosition(double x_m, double delta_m, double kappa) noexcept {
  // Saturate at the int64 range: a position that far out (or NaN, from a
  // run that blew up) must not be an undefined float-to-integer conversion.
  constexpr double kLimit = 9.2e18;  // just inside +-2^63
  const double counts = std::floor(x_m / delta_m + kappa);
  if (!(counts > -kLimit)) return std::numeric_limits<std::int64_t>::min();
  if (counts >= kLimit) return std::numeric_limits<std::int64_t>::max();
  return static_cast<std::int64_t>(counts);
}

Plant::Plant(const PlantParameters& params, const PlantOptions& options)
    : p_(params), opt_(options) {
  p_.Validate();
  opt_.Validate();
  T_ = p_.T_s;
  M_ = p_.m_kg + p_.human.m_h_kg;
  beta_ = p_.b_Ns_per_m + p_.human.b_h_Ns_per_m;
  k_ = p_.human.k_h_N_per_m;
  c_ = p_.c_N;
  cs_ = p_.elements.breakaway_N(c_);
  friction_ = c_ > 0.0 || cs_ > 0.0;
  human_ = p_.human.present();
  mode_ = p_.elements.has_mode();
  amp_ = p_.elements.has_amp_lag();
  jitter_ = p_.elements.has_jitter();
  general_ = mode_ || amp_ || opt_.general_path;
  inv_M_ = 1.0 / M_;
  a_ = beta_ / M_;
  sigma_ = beta_ / (2.0 * M_);
  omega2_ = k_ / M_;
  delta2_ = sigma_ * sigma_ - omega2_;
  r_ = std::sqrt(std::abs(delta2_));
  bracketed_ = opt_.event_tolerance_s > 0.0;
  one_zero_per_interval_ = delta2_ >= 0.0 || T_ * r_ < M_PI;

  const double ratio = p_.td_s / T_;
  delay_k_ = static_cast<int>(std::floor(ratio + 1e-9));
  delay_frac_ = ratio - delay_k_;
  if (delay_frac_ < 1e-9) delay_frac_ = 0.0;
  const int delay_mode = delay_frac_ > 0.0 ? 2 : (delay_k_ > 0 ? 1 : 0);
  history_.assign(static_cast<std::size_t>(delay_k_) + 2, 0.0);

  const int n = opt_.event_substeps;
  full_ = MakePropagator(T_);
  sub_ = MakePropagator(T_ / n);
  if (delay_mode == 2) {
    first_ = MakePropagator(delay_frac_ * T_);
    first_sub_ = MakePropagator(delay_frac_ * T_ / n);
    second_ = MakePropagator((1.0 - delay_frac_) * T_);
    second_sub_ = MakePropagator((1.0 - delay_frac_) * T_ / n);
  }

  // The code path for this scene, chosen once.
  static constexpr AdvanceFn kTable[2][2][3] = {
      {{&Plant::AdvanceImpl<false, false, 0>, &Plant::AdvanceImpl<false, false, 1>,
        &Plant::AdvanceImpl<false, false, 2>},
       {&Plant::AdvanceImpl<false, true, 0>, &Plant::AdvanceImpl<false, true, 1>,
        &Plant::AdvanceImpl<false, true, 2>}},
      {{&Plant::AdvanceImpl<true, false, 0>, &Plant::AdvanceImpl<true, false, 1>,
        &Plant::AdvanceImpl<true, false, 2>},
       {&Plant::AdvanceImpl<true, true, 0>, &Plant::AdvanceImpl<true, true, 1>,
        &Plant::AdvanceImpl<true, true, 2>}}};
  advance_ = kTable[k_ > 0.0][friction_][delay_mode];
  delay_mode_ = delay_mode;
  if (general_) {
    InitGeneral();
    advance_ = &Plant::AdvanceGeneral;
  }
  if (jitter_) {  // a rigid scene's tick stays one indirect call
    advance_inner_ = advance_;
    advance_ = &Plant::AdvanceWithJitter;
  }
  Reset();
}

Plant::Propagator Plant::MakePropagator(double h) const {
  // Exact ZOH propagator: expm([[A, b], [0, 0]] h) with A = [[0, 1], [-k/M, -β/M]],
  // b = [0, 1/M] (Eq. 10 in state-space form).
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  a(0, 1) = 1.0;
  a(1, 0) = -k_ / M_;
  a(1, 1) = -beta_ / M_;
  a(1, 2) = 1.0 / M_;
  const Eigen::Matrix3d e = (a * h).exp();
  Propagator p;
  p.p11 = e(0, 0);
  p.p12 = e(0, 1);
  p.p21 = e(1, 0);
  p.p22 = e(1, 1);
  p.g1 = e(0, 2);
  p.g2 = e(1, 2);
  p.h = h;
  return p;
}

void Plant::Reset() { ResetTo(p_.x0_m, p_.v0_m_s); }

void Plant::ResetTo(double x_m, double v_m_s) {
  if (!std::isfinite(x_m)) ThrowInvalid("initial position x0 must be finite, got ", x_m, " m");
  if (!std::isfinite(v_m_s)) ThrowInvalid("initial velocity v0 must be finite, got ", v_m_s, " m/s");
  x_ = x_m;
  v_ = v_m_s;
  sample_ = 0;
  command_ = 0.0;
  std::fill(history_.begin(), history_.end(), 0.0);
  head_ = 0;
  ext_override_ = false;
  ext_force_ = 0.0;
  hand_position_ = p_.human.hand_position_m;
  friction_work_ = 0.0;
  events_ = 0;
  human_force_ = 0.0;
  x2_ = x_m;  // a structural mode starts undeflected
  v2_ = v_m_s;
  fa_ = 0.0;
  if (jitter_) {
    g_->rng.seed(p_.seed);  // every run from Reset draws the same jitter sequence
    has_spare_ = false;
    DrawJitter();
  }
  if (human_) {
    if (general_) {
      ComputeHumanForceGeneral(0.0, ExternalForce() + k_ * hand_position_);
    } else {
      ComputeHumanForce(ExternalForce() + k_ * hand_position_);
    }
  }
}

void Plant::SetCommand(double force_N) noexcept {
  if (!std::isfinite(force_N)) force_N = 0.0;
  if (p_.max_force_N > 0.0) force_N = std::clamp(force_N, -p_.max_force_N, p_.max_force_N);
  command_ = force_N;
}

void Plant::SetHumanForce(double force_N) noexcept {
  ext_override_ = true;
  ext_force_ = std::isfinite(force_N) ? force_N : 0.0;
  human_ = true;
}

void Plant::SetHandPosition(double x_m) noexcept {
  if (std::isfinite(x_m)) hand_position_ = x_m;
}

std::int64_t Plant::encoder_counts() const noexcept {
  if (!(p_.delta_m > 0.0)) return 0;
  // floor(x/Δ + σ n + κ): the jitter draw shifts the edge like κ does.
  return QuantizePosition(x_, p_.delta_m, jitter_ ? p_.kappa + noise_counts_ : p_.kappa);
}

void Plant::DrawJitter() noexcept {
  // Box-Muller from two 53-bit uniforms, u1 in (0, 1], u2 in [0, 1): a pair
  // of independent normals, the second kept for the next sample.
  if (has_spare_) {
    has_spare_ = false;
    noise_counts_ = spare_counts_;
    return;
  }
  const double u1 = (static_cast<double>(g_->rng() >> 11) + 1.0) * 0x1p-53;
  const double u2 = static_cast<double>(g_->rng() >> 11) * 0x1p-53;
  const double rad = p_.elements.enc_jitter_counts * std::sqrt(-2.0 * std::log(u1));
  noise_counts_ = rad * std::cos(2.0 * M_PI * u2);
  spare_counts_ = rad * std::sin(2.0 * M_PI * u2);
  has_spare_ = true;
}

double Plant::measured_position_m() const noexcept {
  return p_.delta_m > 0.0 ? static_cast<double>(encoder_counts()) * p_.delta_m : x_;
}

double Plant::ExternalForce() const noexcept {
  if (ext_override_) return ext_force_;
  const auto& s = p_.human.force_schedule_N;
  if (!s.empty()) return s[std::min<std::uint64_t>(sample_, s.size() - 1)];
  return p_.human.force_N;
}

void Plant::ComputeHumanForce(double f_last) noexcept {
  // f_last: actuator + exogenous + k_h x_hand over the interval that just ended.
  double accel = 0.0;
  if (!(friction_ && v_ == 0.0)) {
    accel = (f_last - k_ * x_ - beta_ * v_ - (friction_ ? c_ * Sign(v_) : 0.0)) * inv_M_;
  }
  const auto& h = p_.human;
  human_force_ = ExternalForce() - h.m_h_kg * accel - h.b_h_Ns_per_m * v_ -
                 h.k_h_N_per_m * (x_ - hand_position_);
}

void Plant::Advance() noexcept { (this->*advance_)(); }

void Plant::AdvanceWithJitter() noexcept {
  (this->*advance_inner_)();
  DrawJitter();
}

template <bool kSpring, bool kFriction, int kDelay>
void Plant::AdvanceImpl() noexcept {
  const double base = ExternalForce() + (kSpring ? k_ * hand_position_ : 0.0);
  double f_last;
  if constexpr (kDelay == 0) {
    f_last = command_ + base;
    Interval<kSpring, kFriction>(f_last, full_, sub_);
  } else {
    const std::size_t size = history_.size();
    head_ = head_ + 1 == size ? 0 : head_ + 1;
    history_[head_] = command_;  // c_i, the command held over [t_i, t_i+1)
    const auto past = [&](int j) {
      const std::size_t jj = static_cast<std::size_t>(j);
      return history_[head_ >= jj ? head_ - jj : head_ + size - jj];
    };
    if constexpr (kDelay == 1) {
      f_last = past(delay_k_) + base;
      Interval<kSpring, kFriction>(f_last, full_, sub_);
    } else {
      // t_d = (k + φ)T: c_{i-k-1} acts over [t_i, t_i + φT), c_{i-k} after.
      Interval<kSpring, kFriction>(past(delay_k_ + 1) + base, first_, first_sub_);
      f_last = past(delay_k_) + base;
      Interval<kSpring, kFriction>(f_last, second_, second_sub_);
    }
  }
  ++sample_;
  if (human_) ComputeHumanForce(f_last);
}

double Plant::VelocityAt(double x, double v, double f, double t) const noexcept {
  if (k_ == 0.0) {
    const double z = -beta_ / M_ * t;
    return v * std::exp(z) + f / M_ * t * Phi1(z);
  }
  // Coupled: v(t) = e^{-σt} [C v + S (a0 - σ v)], a0 = (f - k x)/M,
  // (C, S) = (cosh, sinh/r)(r t) with r² = σ² - ω² (cos/sin when negative).
  const double a0 = (f - k_ * x) / M_;
  const double u2 = delta2_ * t * t;
  double ec, es;
  if (std::abs(u2) < 1e-4) {
    const double e = std::exp(-sigma_ * t);
    ec = e * (1.0 + u2 / 2.0 * (1.0 + u2 / 12.0 * (1.0 + u2 / 30.0)));
    es = e * t * (1.0 + u2 / 6.0 * (1.0 + u2 / 20.0 * (1.0 + u2 / 42.0)));
  } else if (delta2_ < 0.0) {
    const double r = std::sqrt(-delta2_);
    const double e = std::exp(-sigma_ * t);
    ec = e * std::cos(r * t);
    es = e * std::sin(r * t) / r;
  } else {
    const double r = std::sqrt(delta2_);
    const double e2 = std::exp(-(r + sigma_) * t);
    const double d = std::expm1(2.0 * r * t);
    ec = e2 * (1.0 + 0.5 * d);
    es = e2 * d / (2.0 * r);
  }
  return ec * v + es * (a0 - sigma_ * v);
}

void Plant::StateAt(double* x, double* v, double f, double t) const noexcept {
  if (k_ == 0.0) {
    // x = x0 + v0 t φ1(z) + (f/M) t² φ2(z), v = v0 e^z + (f/M) t φ1(z), z = -β t/M.
    const double z = -a_ * t;
    double p1, p2;
    Phi12(z, &p1, &p2);
    const double ft = f * inv_M_ * t;
    const double xn = *x + *v * t * p1 + ft * t * p2;
    *v = *v * (1.0 + z * p1) + ft * p1;  // e^z = 1 + z φ1(z)
    *x = xn;
    return;
  }
  // Coupled: v(t) = EC v0 + ES (a0 - σ v0), x(t) = x0 + ES v0 + a0 P(t) with
  // EC = e^{-σt} C, ES = e^{-σt} S and P = ∫ ES = (1 - EC - σ ES)/ω², the step
  // response of P'' + 2σ P' + ω² P = 1 (Taylor series while σt, ωt <= 1).
  const double a0 = (f - k_ * *x) / M_;
  const double u2 = delta2_ * t * t;
  double ec, es;
  if (std::abs(u2) < 1e-4) {
    const double e = std::exp(-sigma_ * t);
    ec = e * (1.0 + u2 / 2.0 * (1.0 + u2 / 12.0 * (1.0 + u2 / 30.0)));
    es = e * t * (1.0 + u2 / 6.0 * (1.0 + u2 / 20.0 * (1.0 + u2 / 42.0)));
  } else if (delta2_ < 0.0) {
    const double e = std::exp(-sigma_ * t);
    ec = e * std::cos(r_ * t);
    es = e * std::sin(r_ * t) / r_;
  } else {
    const double e2 = std::exp(-(r_ + sigma_) * t);
    const double d = std::expm1(2.0 * r_ * t);
    ec = e2 * (1.0 + 0.5 * d);
    es = e2 * d / (2.0 * r_);
  }
  double p;
  const double st = sigma_ * t, w2t2 = omega2_ * t * t;
  if (st <= 1.0 && w2t2 <= 1.0) {
    double d0 = 0.0, d1 = 0.5 * t * t, sum = d1;  // d_j = c_j t^j for j = 1, 2, ...
    for (int j = 1; j < 60; ++j) {
      const double next = -(2.0 * st * (j + 1) * d1 + w2t2 * d0) * kInv.v[j + 2] * kInv.v[j + 1];
      sum += next;
      if (std::abs(next) < 1e-17 * std::abs(sum) && std::abs(d1) < 1e-17 * std::abs(sum)) break;
      d0 = d1;
      d1 = next;
    }
    p = sum;
  } else {
    const double one_minus = 1.0 - ec - sigma_ * es;
    if (one_minus > 1e-3) {
      p = one_minus / omega2_;
    } else {
      // Soft spring, heavy damping, long interval: cancellation; use expm.
      Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
      a(0, 1) = 1.0;
      a(1, 0) = -omega2_;
      a(1, 1) = -2.0 * sigma_;
      a(1, 2) = 1.0;
      p = (a * t).exp()(0, 2);
    }
  }
  const double xn = *x + es * *v + a0 * p;
  *v = ec * *v + es * (a0 - sigma_ * *v);
  *x = xn;
}

double Plant::FirstZeroCoupled(double x, double v, double f) const noexcept {
  // v(t) ∝ v C(t) + w S(t), w = a0 - σ v, with (C, S) = (cos, sin/r)(rt) when
  // underdamped, (cosh, sinh/r) when overdamped, (1, t) when critical.
  constexpr double kNone = std::numeric_limits<double>::infinity();
  const double w = (f - k_ * x) / M_ - sigma_ * v;
  if (r_ == 0.0) {
    if (v == 0.0 || w == 0.0) return kNone;
    const double t = -v / w;
    return t > 0.0 ? t : kNone;
  }
  if (delta2_ < 0.0) {
    if (v == 0.0) return M_PI / r_;       // from rest: back to zero after half a period
    if (w == 0.0) return 0.5 * M_PI / r_;
    const double g = -r_ * v / w;         // tan(rt) = g
    return (g > 0.0 ? std::atan(g) : M_PI + std::atan(g)) / r_;
  }
  if (v == 0.0 || w == 0.0) return kNone;
  const double g = -r_ * v / w;           // tanh(rt) = g
  if (!(g > 0.0 && g < 1.0)) return kNone;
  return std::atanh(g) / r_;
}

double Plant::LocateZeroCoupled(double x, double v, double f, double len,
                                double s) const noexcept {
  // Zero of F(t) = s v(t) on (0, len] with F(0+) > 0 >= F(len); from rest
  // (v = 0) use F(t) = s v(t)/t, whose value at 0 is s times the acceleration.
  const bool from_rest = v == 0.0;
  const auto F = [&](double t) {
    const double vt = s * VelocityAt(x, v, f, t);
    return from_rest ? vt / t : vt;
  };
  double ta = 0.0, fa = from_rest ? s * (f - k_ * x) / M_ : s * v;
  double tb = len, fb = F(len);
  if (fb > 0.0) return -1.0;
  if (fb == 0.0 && !from_rest) return len;
  const double tol = std::max(opt_.event_tolerance_s, 4.0 * std::numeric_limits<double>::epsilon() * len);
  int side = 0;
  for (int it = 0; it < 200 && tb - ta > tol; ++it) {
    double tc = (ta * fb - tb * fa) / (fb - fa);
    if (!(tc > ta && tc < tb)) tc = 0.5 * (ta + tb);
    const double fc = F(tc);
    if (fc > 0.0) {
      ta = tc;
      fa = fc;
      if (side == -1) fb *= 0.5;
      side = -1;
    } else if (fc < 0.0) {
      tb = tc;
      fb = fc;
      if (side == 1) fa *= 0.5;
      side = 1;
    } else {
      return tc;
    }
  }
  return tb;
}

template <bool kSpring, bool kFriction>
void Plant::Interval(double f, const Propagator& full, const Propagator& sub) noexcept {
  if constexpr (!kFriction) {
    (void)sub;
    const double xn = full.p11 * x_ + full.p12 * v_ + full.g1 * f;
    v_ = full.p21 * x_ + full.p22 * v_ + full.g2 * f;
    x_ = xn;
  } else if constexpr (!kSpring) {
    (void)sub;
    // Uncoupled: velocity is monotone with constant force, so at most one
    // event (stop) per interval followed by a slide from rest or a stick.
    double s;
    if (v_ == 0.0) {
      if (std::abs(f) <= cs_) return;  // stuck for the whole interval (c_static = c without stiction)
      s = Sign(f);
    } else {
      s = Sign(v_);
    }
    const double fs = f - c_ * s;
    const double xn = full.p11 * x_ + full.p12 * v_ + full.g1 * fs;
    const double vn = full.p21 * x_ + full.p22 * v_ + full.g2 * fs;
    if (vn * s > 0.0) {
      friction_work_ += c_ * std::abs(xn - x_);
      x_ = xn;
      v_ = vn;
      return;
    }
    if (v_ == 0.0) return;  // rounding at a vanishing slide from rest: stays put
    ++events_;
    // Stop instant: M v' = fs - β v, v(t*) = 0 => t* = (M/β) log1p(-β v0/fs).
    double tstop = full.h;
    if (fs * s < 0.0) {
      const double z = -beta_ * v_ / fs;
      tstop = std::min(full.h, -M_ * v_ / fs * Log1pOverZ(z));
    }
    double x = x_, v = v_;
    StateAt(&x, &v, fs, tstop);
    friction_work_ += c_ * std::abs(x - x_);
    x_ = x;
    v_ = 0.0;
    v = 0.0;
    const double rest = full.h - tstop;
    if (rest > 0.0 && std::abs(f) > cs_) {
      // Breakaway the other way for the remainder of the interval.
      const double fr = f - c_ * Sign(f);
      StateAt(&x, &v, fr, rest);
      if (v * Sign(f) > 0.0) {
        friction_work_ += c_ * std::abs(x - x_);
        x_ = x;
        v_ = v;
      }
      ++events_;
    }
  } else {
    if (bracketed_) {
      CoupledFriction<true>(f, full, sub);
    } else {
      CoupledFriction<false>(f, full, sub);
    }
  }
}

template <bool kBracketed>
void Plant::CoupledFriction(double f, const Propagator& full, const Propagator& sub) noexcept {
  // Coupled through the hand spring: repeat (slide to the first velocity zero,
  // then stick or reverse) until the interval is used up.
  double remaining = full.h;
  bool precomputed = true;  // the segment still starts at the interval start
  for (int ev = 0; ev < kMaxEventsPerInterval && remaining > 0.0; ++ev) {
    double s;
    if (v_ == 0.0) {
      const double g = f - k_ * x_;
      if (std::abs(g) <= cs_) return;  // stuck: x fixed, so g stays constant
      s = Sign(g);
    } else {
      s = Sign(v_);
    }
    const double fs = f - c_ * s;
    double elapsed;
    if constexpr (!kBracketed) {
      (void)sub;
      if (precomputed) {
        const double xn = full.p11 * x_ + full.p12 * v_ + full.g1 * fs;
        const double vn = full.p21 * x_ + full.p22 * v_ + full.g2 * fs;
        if (vn * s > 0.0 && one_zero_per_interval_) {
          friction_work_ += c_ * std::abs(xn - x_);
          x_ = xn;
          v_ = vn;
          return;
        }
      }
      const double tz = FirstZeroCoupled(x_, v_, fs);
      double x = x_, v = v_;
      if (!(tz < remaining)) {
        StateAt(&x, &v, fs, remaining);
        friction_work_ += c_ * std::abs(x - x_);
        x_ = x;
        v_ = v * s > 0.0 ? v : 0.0;
        return;
      }
      StateAt(&x, &v, fs, tz);
      friction_work_ += c_ * std::abs(x - x_);
      x_ = x;
      v_ = 0.0;
      ++events_;
      elapsed = tz;
    } else {
      const int n = opt_.event_substeps;
      const double hs = precomputed ? sub.h : remaining / n;
      elapsed = 0.0;
      bool stopped = false;
      for (int j = 0; j < n; ++j) {
        double xn, vn;
        if (precomputed) {
          xn = sub.p11 * x_ + sub.p12 * v_ + sub.g1 * fs;
          vn = sub.p21 * x_ + sub.p22 * v_ + sub.g2 * fs;
        } else {
          xn = x_;
          vn = v_;
          StateAt(&xn, &vn, fs, hs);
        }
        if (vn * s > 0.0) {
          friction_work_ += c_ * std::abs(xn - x_);
          x_ = xn;
          v_ = vn;
          elapsed += hs;
          continue;
        }
        double tz = LocateZeroCoupled(x_, v_, fs, hs, s);
        if (tz < 0.0) tz = hs;
        double x = x_, v = v_;
        StateAt(&x, &v, fs, tz);
        friction_work_ += c_ * std::abs(x - x_);
        x_ = x;
        v_ = 0.0;
        elapsed += tz;
        stopped = true;
        ++events_;
        break;
      }
      if (!stopped) return;
    }
    remaining -= elapsed;
    if (remaining <= 4.0 * std::numeric_limits<double>::epsilon() * full.h) return;
    precomputed = false;
  }
}

// ---------------------------------------------------------------------------
// General path: structural mode, amplifier lag (or PlantOptions::general_path).

void Plant::InitGeneral() {
  const auto& el = p_.elements;
  const auto& hu = p_.human;
  const double m = p_.m_kg, b = p_.b_Ns_per_m;
  Eigen::Matrix<double, kN, kN> a = Eigen::Matrix<double, kN, kN>::Zero();
  Eigen::Matrix<double, kN, kW> bw = Eigen::Matrix<double, kN, kW>::Zero();
  a(0, 1) = 1.0;
  if (mode_) {
    const double r = el.mode_mass_ratio;
    const double mu = r * (1.0 - r) * m;  // reduced mass of the free-free pair
    const double w = 2.0 * M_PI * el.mode_f_hz;
    const double km = w * w * mu, bm = 2.0 * el.mode_zeta * w * mu;
    g_->m1 = (1.0 - r) * m;
    const double m2 = r * m + hu.m_h_kg;
    a(1, 0) = -km / g_->m1;
    a(1, 1) = -(b + bm) / g_->m1;
    a(1, 2) = km / g_->m1;
    a(1, 3) = bm / g_->m1;
    a(2, 3) = 1.0;
    a(3, 0) = km / m2;
    a(3, 1) = bm / m2;
    a(3, 2) = -(km + hu.k_h_N_per_m) / m2;
    a(3, 3) = -(bm + hu.b_h_Ns_per_m) / m2;
    bw(3, 2) = 1.0 / m2;
  } else {
    g_->m1 = M_;
    a(1, 0) = -k_ / M_;
    a(1, 1) = -beta_ / M_;
    bw(1, 2) = 1.0 / M_;
  }
  bw(1, 1) = 1.0 / g_->m1;
  if (amp_) {
    const double wa = 2.0 * M_PI * el.amp_bw_hz;
    a(1, 4) = 1.0 / g_->m1;
    a(4, 4) = -wa;
    bw(4, 0) = wa;
  } else {
    bw(1, 0) = 1.0 / g_->m1;
  }
  g_->aug_slide.setZero();
  g_->aug_slide.topLeftCorner<kN, kN>() = a;
  g_->aug_slide.topRightCorner<kN, kW>() = bw;
  g_->aug_stick = g_->aug_slide;
  g_->aug_stick.topRows<2>().setZero();  // stuck motor side: x1 fixed, x1' = 0

  // Sub-intervals: at most π/4 of the fastest eigenvalue's rotation each, so
  // the sign test sees every velocity zero or breakaway a sub-interval apart.
  int n = 1;
  if (friction_) {
    double lam = 0.0;
    Eigen::Matrix<double, kN, kN> as = g_->aug_stick.topLeftCorner<kN, kN>();
    for (const auto* mat : {&a, &as}) {
      Eigen::EigenSolver<Eigen::Matrix<double, kN, kN>> es(*mat, false);
      for (int i = 0; i < kN; ++i) lam = std::max(lam, std::abs(es.eigenvalues()(i)));
    }
    const double need = std::ceil(4.0 * T_ * lam / M_PI);
    n = std::max(opt_.event_substeps, static_cast<int>(std::min(need, 1e6)));
  }
  gen_substeps_ = n;
  const auto maps = [&](double len) {
    SegmentMaps sm;
    sm.n = n;
    sm.slide = MakeLinearMap(g_->aug_slide, len / n);
    sm.stick = MakeLinearMap(g_->aug_stick, len / n);
    return sm;
  };
  g_->seg_full = maps(T_);
  if (delay_mode_ == 2) {
    g_->seg_first = maps(delay_frac_ * T_);
    g_->seg_second = maps((1.0 - delay_frac_) * T_);
  }
}

Plant::LinearMap Plant::MakeLinearMap(const Aug& aug, double h) const {
  const Eigen::Matrix<double, kN + kW, kN + kW> e = (Eigen::Matrix<double, kN + kW, kN + kW>(aug) * h).exp();
  LinearMap lm;
  lm.phi = e.topLeftCorner<kN, kN>();
  lm.gam = e.topRightCorner<kN, kW>();
  lm.h = h;
  return lm;
}

Plant::Vec Plant::StateVec() const noexcept {
  Vec z;
  z << x_, v_, x2_, v2_, fa_;
  return z;
}

void Plant::SetState(const Vec& z) noexcept {
  x_ = z(0);
  v_ = z(1);
  x2_ = z(2);
  v2_ = z(3);
  fa_ = z(4);
}

double Plant::NetMotorForce(const Vec& z, double u, double e) const noexcept {
  const double acc = g_->aug_slide.block<1, kN>(1, 0).dot(z.transpose()) + g_->aug_slide(1, kN) * u +
                     g_->aug_slide(1, kN + 2) * e;
  return g_->m1 * acc;
}

void Plant::AdvanceGeneral() noexcept {
  const double e = ExternalForce() + k_ * hand_position_;
  double u_last = command_;
  if (delay_mode_ == 0) {
    GeneralSegment(u_last, e, g_->seg_full);
  } else {
    const std::size_t size = history_.size();
    head_ = head_ + 1 == size ? 0 : head_ + 1;
    history_[head_] = command_;
    const auto past = [&](int j) {
      const std::size_t jj = static_cast<std::size_t>(j);
      return history_[head_ >= jj ? head_ - jj : head_ + size - jj];
    };
    if (delay_mode_ == 1) {
      u_last = past(delay_k_);
      GeneralSegment(u_last, e, g_->seg_full);
    } else {
      GeneralSegment(past(delay_k_ + 1), e, g_->seg_first);
      u_last = past(delay_k_);
      GeneralSegment(u_last, e, g_->seg_second);
    }
  }
  ++sample_;
  if (human_) ComputeHumanForceGeneral(u_last, e);
}

void Plant::GeneralSegment(double u, double e, const SegmentMaps& maps) noexcept {
  for (int j = 0; j < maps.n; ++j) GeneralStep(u, e, maps);
}

void Plant::GeneralStep(double u, double e, const SegmentMaps& maps) noexcept {
  static_assert(TaylorSeries::kRows == kN + kW, "series rows = augmented state");
  Vec z = StateVec();
  const auto apply = [](const LinearMap& lm, const Vec& z0, double u0, double g0, double e0) {
    Eigen::Matrix<double, kW, 1> w;
    w << u0, g0, e0;
    return Vec(lm.phi * z0 + lm.gam * w);
  };
  if (!friction_) {
    SetState(apply(maps.slide, z, u, 0.0, e));
    return;
  }
  const double h = maps.slide.h;
  const double tol = opt_.event_tolerance_s > 0.0
                         ? opt_.event_tolerance_s
                         : 4.0 * std::numeric_limits<double>::epsilon() * h;
  TaylorSeries series;  // exact propagation from the current z over (0, left]
  const auto build = [&](const Vec& z0, double g, bool stuck, double len) {
    TaylorSeries::Col y0;
    y0 << z0, u, g, e;
    if (stuck) {
      series.Build(g_->aug_stick, y0, len);
    } else {
      series.Build(g_->aug_slide, y0, len);
    }
  };
  const auto at = [&](double t, bool stuck, const Vec& z0) {
    Vec out = series.At(t).head<kN>();
    if (stuck) {  // exactly, not to the rounding of the series
      out(0) = z0(0);
      out(1) = 0.0;
    }
    return out;
  };
  double left = h;
  bool pre = true;  // still at the sub-interval start: the precomputed maps apply
  for (int ev = 0; ev < kMaxEventsPerInterval && left > 4.0 * std::numeric_limits<double>::epsilon() * h; ++ev) {
    double s;
    if (z(1) == 0.0) {
      const double fnet = NetMotorForce(z, u, e);
      if (std::abs(fnet) <= cs_) {
        if (!pre) build(z, 0.0, true, left);
        Vec zt = pre ? apply(maps.stick, z, u, 0.0, e) : at(left, true, z);
        zt(0) = z(0);
        zt(1) = 0.0;
        const double fend = cs_ - std::abs(NetMotorForce(zt, u, e));
        if (fend >= 0.0) {  // stuck to the end (a breakaway and re-stick inside is not resolved)
          z = zt;
          break;
        }
        // Breakaway: first t with |net force| > c_static.
        if (pre) build(z, 0.0, true, left);
        const auto F = [&](double t) { return cs_ - std::abs(NetMotorForce(at(t, true, z), u, e)); };
        const double tb = IllinoisRoot<true>(F, cs_ - std::abs(fnet), left, fend, tol);
        z = at(tb, true, z);
        ++events_;
        left -= tb;
        pre = false;
        continue;  // slides from rest with |net force| > c_static
      }
      s = Sign(fnet);
    } else {
      s = Sign(z(1));
    }
    const double g = -c_ * s;
    if (!pre) build(z, g, false, left);
    const Vec zt = pre ? apply(maps.slide, z, u, g, e) : at(left, false, z);
    if (zt(1) * s > 0.0) {
      friction_work_ += c_ * std::abs(zt(0) - z(0));
      z = zt;
      break;
    }
    // The motor side stops inside: first zero of s x1'(t) (of s x1'(t)/t from rest).
    if (pre) build(z, g, false, left);
    const bool from_rest = z(1) == 0.0;
    const auto F = [&](double t) {
      const double vt = s * at(t, false, z)(1);
      return from_rest ? vt / t : vt;
    };
    const double fa0 = from_rest ? s * (NetMotorForce(z, u, e) + g) / g_->m1 : s * z(1);
    const double fb0 = from_rest ? s * zt(1) / left : s * zt(1);
    const double tz = fb0 == 0.0 ? left : IllinoisRoot<false>(F, fa0, left, fb0, tol);
    Vec zs = tz == left ? zt : at(tz, false, z);
    friction_work_ += c_ * std::abs(zs(0) - z(0));
    zs(1) = 0.0;
    z = zs;
    ++events_;
    left -= tz;
    pre = false;
  }
  SetState(z);
}

void Plant::ComputeHumanForceGeneral(double u, double e) noexcept {
  const auto& h = p_.human;
  Eigen::Matrix<double, kN + kW, 1> y;
  y << StateVec(), u, 0.0, e;
  if (mode_) {  // the hand holds the handle side
    const double a2 = g_->aug_slide.row(3).dot(y.transpose());
    human_force_ = ExternalForce() - h.m_h_kg * a2 - h.b_h_Ns_per_m * v2_ -
                   h.k_h_N_per_m * (x2_ - hand_position_);
    return;
  }
  double a1 = 0.0;
  if (!(friction_ && v_ == 0.0)) {
    y(kN + 1) = -c_ * Sign(v_);
    a1 = g_->aug_slide.row(1).dot(y.transpose());
  }
  human_force_ = ExternalForce() - h.m_h_kg * a1 - h.b_h_Ns_per_m * v_ -
                 h.k_h_N_per_m * (x_ - hand_position_);
}

}  // namespace hapticrig
