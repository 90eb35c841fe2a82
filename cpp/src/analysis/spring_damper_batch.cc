#include "hapticrig/analysis/spring_damper_batch.h"

#include "parabolic_bracket.h"
#include "parallel_for.h"

#include <algorithm>
#include <exception>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <utility>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

namespace hapticrig::analysis {
namespace {

using cd = std::complex<double>;
constexpr double kPi = 3.14159265358979323846;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// a / b without the library's Annex-G division (the operands here are finite and
// of moderate size, so the plain formula loses nothing)
inline cd Div(cd a, cd b) {
  const double d = b.real() * b.real() + b.imag() * b.imag();
  return {(a.real() * b.real() + a.imag() * b.imag()) / d,
          (a.imag() * b.real() - a.real() * b.imag()) / d};
}
inline cd Mul(cd a, cd b) {
  return {a.real() * b.real() - a.imag() * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

// -- polynomial roots --------------------------------------------------------------------
// Diagonal similarity scaling by powers of two (Parlett-Reinsch, as LAPACK's
// dgebal does before dgeev): the eigenvalues are unchanged, their accuracy improves.
template <class Mat>
void Balance(Mat& A) {
  const int d = static_cast<int>(A.rows());
  constexpr double radix = 2.0, sqrdx = 4.0;
  bool done = false;
  for (int sweep = 0; !done && sweep < 100; ++sweep) {
    done = true;
    for (int i = 0; i < d; ++i) {
      double c = 0.0, r = 0.0;
      for (int j = 0; j < d; ++j) {
        if (j == i) continue;
        c += std::abs(A(j, i));
        r += std::abs(A(i, j));
      }
      if (c == 0.0 || r == 0.0) continue;
      double g = r / radix, f = 1.0;
      const double s = c + r;
      while (c < g) {
        f *= radix;
        c *= sqrdx;
      }
      g = r * radix;
      while (c > g) {
        f /= radix;
        c /= sqrdx;
      }
      if ((c + r) / f < 0.95 * s) {
        done = false;
        A.row(i) /= f;
        A.col(i) *= f;
      }
    }
  }
}

template <class Mat>
void CompanionRoots(const double* desc, int d, std::vector<cd>& out) {
  // the companion matrix is already upper Hessenberg: straight to the real Schur form
  Mat A = Mat::Zero(d, d);
  for (int j = 0; j < d; ++j) A(0, j) = -desc[j + 1] / desc[0];
  for (int i = 1; i < d; ++i) A(i, i - 1) = 1.0;
  Balance(A);
  out.clear();
  if (d == 1) {
    out.push_back(A(0, 0));
    return;
  }
  Eigen::RealSchur<Mat> schur(d);
  const Mat Q = Mat::Identity(d, d);
  schur.computeFromHessenberg(A, Q, /*computeU=*/false);
  if (schur.info() != Eigen::Success) return;
  const Mat& Tm = schur.matrixT();
  for (int i = 0; i < d;) {
    if (i + 1 < d && Tm(i + 1, i) != 0.0) {
      // a 2x2 block: a complex pair
      const double p = 0.5 * (Tm(i, i) - Tm(i + 1, i + 1));
      const double t0 = Tm(i + 1, i), t1 = Tm(i, i + 1);
      const double mx = std::max(std::abs(p), std::max(std::abs(t0), std::abs(t1)));
      const double p0 = p / mx;
      const double z = mx * std::sqrt(std::abs(p0 * p0 + (t0 / mx) * (t1 / mx)));
      const double re = Tm(i + 1, i + 1) + p;
      out.emplace_back(re, z);
      out.emplace_back(re, -z);
      i += 2;
    } else {
      out.emplace_back(Tm(i, i), 0.0);
      i += 1;
    }
  }
}

// Roots of the descending polynomial desc[0..d] (desc[0] != 0); empty on failure.
bool RootsDescending(const double* desc, int d, std::vector<cd>& out) {
  out.clear();
  if (d < 1) return true;
  if (d <= 48) {
    using Small = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 48, 48>;
    CompanionRoots<Small>(desc, d, out);
  } else {
    CompanionRoots<Eigen::MatrixXd>(desc, d, out);
  }
  return static_cast<int>(out.size()) == d;
}

// -- the loop of one configuration ------------------------------------------------------
struct Factor {
  cd c0, c1;  // c0 + c1 s
};

class Loop {
 public:
  Loop(const OffsetPlant& plant, int k, int n)
      : plant_(plant), k_(k), n_(n), T_(plant.period_s) {}

  // The configuration of the next row (the buffers are reused).
  void Reset(double B, double oma) {
    B_ = B;
    oma_ = oma;
  }

  // Builds P~ and R~; false if they are not representable in double precision.
  bool Build() {
    const double T = T_;
    const int e = n_ == 0 ? 1 : 0;
    const int np = static_cast<int>(plant_.pole_offsets.size());
    const int nz = static_cast<int>(plant_.zero_offsets.size());
    const int pads = np - nz + k_;
    auto scaled = [T](cd d) { return Factor{-d / T, 1.0 + d / 2.0}; };
    auto unscaled = [T](cd d) { return Factor{-d, T * (2.0 + d) / 2.0}; };
    const Factor pad{1.0, -T / 2.0};
    const cd da = -oma_;
    t1_.clear();
    t2_.clear();
    r_.clear();
    for (const cd& p : plant_.pole_offsets) t1_.push_back(scaled(p));
    for (int i = 0; i < n_; ++i) t1_.push_back(scaled(da));
    for (int i = 0; i < k_ + e; ++i) t1_.push_back(unscaled(-1.0));
    for (const cd& z : plant_.zero_offsets) t2_.push_back(unscaled(z));
    t2_.push_back(scaled(0.0));
    for (int i = 0; i < n_ - 1 + e; ++i) t2_.push_back(unscaled(-1.0));
    for (int i = 0; i < pads; ++i) t2_.push_back(pad);
    for (const cd& z : plant_.zero_offsets) r_.push_back(unscaled(z));
    for (int i = 0; i < n_; ++i) r_.push_back(scaled(da));
    for (int i = 0; i < e; ++i) r_.push_back(unscaled(-1.0));
    for (int i = 0; i < pads; ++i) r_.push_back(pad);
    double logs = 0.0;
    int count = 0;
    for (const Factor& f : t1_) {
      if (f.c1 == 0.0) continue;
      const double mag = std::abs(f.c0) / std::abs(f.c1);
      if (std::isfinite(mag) && mag > 0.0) {
        logs += std::log(mag);
        ++count;
      }
    }
    s0_ = count > 0 ? std::exp(logs / count) : 1.0 / T;
    double l1 = 0.0, l2 = 0.0, lr = 0.0;
    Product(t1_, p1_, l1);
    Product(t2_, p2_, l2);
    Product(r_, pr_, lr);
    const double Tnp = std::pow(T, np);
    const double c2_unit = (plant_.gain / Tnp) * std::pow(oma_ / T, n_);
    const double cr = plant_.gain / Tnp;
    const double s2 = c2_unit * std::exp(l2 - l1);
    const double sr = cr * std::exp(lr - l1);
    if (!std::isfinite(s2) || !std::isfinite(sr)) return false;
    const std::size_t L = p1_.size();
    if (p2_.size() != L || pr_.size() != L) return false;
    P_.assign(L, 0.0);
    R_.assign(L, 0.0);
    for (std::size_t i = 0; i < L; ++i) {
      P_[i] = p1_[i].real() + B_ * (s2 * p2_[i]).real();
      R_[i] = (sr * pr_[i]).real();
      if (!std::isfinite(P_[i]) || !std::isfinite(R_[i])) return false;
    }
    return true;
  }

  // K at which z = e^{j theta} is a closed-loop pole: -(z^k / G + B D H^n).
  cd F(double theta) const {
    // one sine/cosine pair: W = e^{j theta} - 1 = (-2 s^2, 2 s c), s, c of theta/2
    const double sh = std::sin(0.5 * theta), ch = std::cos(0.5 * theta);
    const cd W(-2.0 * sh * sh, 2.0 * sh * ch);
    const cd z = 1.0 + W;
    const cd zk = IntPow(z, k_);
    cd num = 1.0, den = plant_.gain;
    for (const cd& p : plant_.pole_offsets) num = Mul(num, W - p);
    for (const cd& q : plant_.zero_offsets) den = Mul(den, W - q);
    cd dmp = Div(W, T_ * z);
    if (n_ > 0) dmp = Mul(dmp, IntPow(Div(oma_ * z, W + oma_), n_));
    return -(Mul(zk, Div(num, den)) + B_ * dmp);
  }

  // Stable at K: (stable, decided); undecided rows go to the per-configuration path.
  std::pair<bool, bool> Stable(double K, double routh_rel) {
    const std::size_t L = P_.size();
    c_.resize(L);
    bool finite = true;
    for (std::size_t i = 0; i < L; ++i) {
      c_[i] = P_[i] + K * R_[i];
      finite = finite && std::isfinite(c_[i]);
    }
    if (!finite || c_[L - 1] == 0.0 || c_[0] == 0.0) return {false, false};
    bool trusted = true;
    const bool st = Routh(routh_rel, trusted);
    if (trusted) return {st, true};
    desc_.assign(c_.rbegin(), c_.rend());
    if (!RootsDescending(desc_.data(), static_cast<int>(L) - 1, roots_)) return {false, false};
    double mx = -kInf;
    for (const cd& s : roots_) mx = std::max(mx, s.real());
    return {mx < 0.0, true};
  }

  double Polish(double theta, int steps) const {
    const double th0 = theta;
    if (!(th0 > 0.0 && th0 < kPi)) return th0;
    double x0 = th0, x1 = th0 * (1.0 + 1e-7);
    double f0 = F(x0).imag(), f1 = F(x1).imag();
    for (int i = 0; i < steps; ++i) {
      if (f1 == f0) break;
      const double x2 = x1 - f1 * (x1 - x0) / (f1 - f0);
      if (!(x2 > 0.0 && x2 < kPi) || std::abs(x2 - th0) > 0.05 * th0 + 1e-12) break;
      x0 = x1;
      f0 = f1;
      x1 = x2;
      f1 = F(x1).imag();
    }
    return std::abs(f1) <= std::abs(F(th0).imag()) ? x1 : th0;
  }

  const std::vector<double>& P() const { return P_; }
  const std::vector<double>& R() const { return R_; }
  double s0() const { return s0_; }
  double T() const { return T_; }
  int degree() const { return static_cast<int>(P_.size()) - 1; }

  static cd IntPow(cd x, int n) {
    cd out = 1.0;
    while (n > 0) {
      if (n & 1) out = Mul(out, x);
      x = Mul(x, x);
      n >>= 1;
    }
    return out;
  }

 private:
  void Product(const std::vector<Factor>& fs, std::vector<cd>& out, double& log_scale) const {
    out.assign(1, cd(1.0));
    log_scale = 0.0;
    for (const Factor& f : fs) {
      cd g0 = f.c0, g1 = f.c1 * s0_;
      const double nrm = std::max(std::abs(g0), std::abs(g1));
      log_scale += std::log(nrm);
      g0 /= nrm;
      g1 /= nrm;
      out.push_back(0.0);
      for (std::size_t i = out.size() - 1; i > 0; --i) out[i] = Mul(out[i], g0) + Mul(out[i - 1], g1);
      out[0] = Mul(out[0], g0);
    }
  }

  // Hurwitz test of c_ (ascending): all roots in Re s < 0 iff the first column
  // of the Routh array has one sign; a tiny pivot clears `trusted`.
  bool Routh(double routh_rel, bool& trusted) {
    const int L = static_cast<int>(c_.size());
    const int w = (L + 1) / 2;
    r0_.assign(w, 0.0);
    r1_.assign(w, 0.0);
    for (int i = 0; i < L; ++i) {
      const double v = c_[L - 1 - i];
      if (i % 2 == 0) {
        r0_[i / 2] = v;
      } else {
        r1_[i / 2] = v;
      }
    }
    const double sign = (r0_[0] > 0) - (r0_[0] < 0);
    trusted = r0_[0] != 0.0;
    bool stable = true;
    nxt_.assign(w, 0.0);
    for (int it = 0; it < L - 1; ++it) {
      const double piv = r1_[0];
      double scale = 0.0, scale0 = 0.0;
      for (int j = 0; j < w; ++j) {
        scale = std::max(scale, std::abs(r1_[j]));
        scale0 = std::max(scale0, std::abs(r0_[j]));
      }
      const bool ok = std::abs(piv) > routh_rel * std::max(scale, scale0 * 1e-300);
      trusted = trusted && ok && scale > 0.0;
      const double ps = (piv > 0) - (piv < 0);
      stable = stable && ps == sign;
      const double safe = piv != 0.0 ? piv : 1.0;
      const double ratio = r0_[0] / safe;
      for (int j = 0; j + 1 < w; ++j) nxt_[j] = r0_[j + 1] - ratio * r1_[j + 1];
      nxt_[w - 1] = 0.0;
      std::swap(r0_, r1_);
      std::swap(r1_, nxt_);
    }
    return stable;
  }

  const OffsetPlant& plant_;
  int k_, n_;
  double B_ = 0.0, oma_ = 1.0, T_, s0_ = 1.0;
  std::vector<Factor> t1_, t2_, r_;
  std::vector<cd> p1_, p2_, pr_, roots_;
  std::vector<double> P_, R_, c_, desc_, r0_, r1_, nxt_;
};

UncoupledBoundary BoundaryOf(Loop& loop, const double* K, const BoundaryOptions& opt,
                             std::vector<std::pair<double, double>>& cand, std::vector<cd>& lam,
                             std::vector<double>& S, std::vector<double>& desc) {
  UncoupledBoundary out;
  out.k_max_N_per_m = 0.0;
  out.theta_star_rad = kNaN;
  out.first_k_N_per_m = kInf;
  out.first_theta_rad = kNaN;
  out.decided = false;
  if (!loop.Build() || loop.degree() > opt.max_degree || loop.degree() < 1) return out;
  const auto& P = loop.P();
  const auto& R = loop.R();
  const int n1 = static_cast<int>(P.size());
  cand.clear();
  cand.emplace_back(R[0] != 0.0 ? -P[0] / R[0] : kNaN, 0.0);
  cand.emplace_back(R[n1 - 1] != 0.0 ? -P[n1 - 1] / R[n1 - 1] : kNaN, kPi);
  // S(lambda) = Po Re - Pe Ro, even/odd parts sign-alternated (s = j W, lambda = W^2)
  const int ne = (n1 + 1) / 2, no = n1 / 2;
  auto part = [](const std::vector<double>& c, int start, int i) {
    return c[start + 2 * i] * ((i % 2) ? -1.0 : 1.0);
  };
  const int w = std::max(no + ne - 1, 0);
  S.assign(std::max(w, 1), 0.0);
  for (int i = 0; i < no; ++i)
    for (int j = 0; j < ne; ++j) S[i + j] += part(P, 1, i) * part(R, 0, j);
  for (int i = 0; i < ne; ++i)
    for (int j = 0; j < no; ++j) S[i + j] -= part(P, 0, i) * part(R, 1, j);
  bool okS = w >= 1 && S[0] != 0.0 && S[w - 1] != 0.0;
  for (int i = 0; i < w && okS; ++i) okS = std::isfinite(S[i]);
  if (!okS) return out;
  if (w > 1) {
    desc.assign(S.rbegin() + (static_cast<int>(S.size()) - w), S.rend());
    if (!RootsDescending(desc.data(), w - 1, lam)) return out;
    for (const cd& l : lam) {
      if (!(l.real() > 0.0 && std::abs(l.imag()) <= opt.real_root_rel * std::abs(l))) continue;
      double th = 2.0 * std::atan(std::sqrt(l.real()) * loop.s0() * loop.T() / 2.0);
      if (opt.polish_steps > 0) th = loop.Polish(th, opt.polish_steps);
      const cd Fv = loop.F(th);
      const bool good = std::abs(Fv.imag()) <= 1e-6 * std::abs(Fv) + 1e-300;
      cand.emplace_back(good ? Fv.real() : kNaN, th);
    }
  }
  for (auto& c : cand)
    if (!(c.first > 0.0 && std::isfinite(c.first))) c.first = kInf;
  auto byK = [](const auto& a, const auto& b) { return a.first < b.first; };
  std::stable_sort(cand.begin(), cand.end(), byK);
  // de-duplicate K within 1e-12 relative (the first of a run is kept)
  double last = cand[0].first;
  for (std::size_t j = 1; j < cand.size(); ++j) {
    const double Kj = cand[j].first;
    if (std::isfinite(Kj) && std::abs(Kj - last) <= 1e-12 * Kj) {
      cand[j].first = kInf;
    } else {
      last = Kj;
    }
  }
  std::stable_sort(cand.begin(), cand.end(), byK);
  out.first_k_N_per_m = cand[0].first;
  out.first_theta_rad = std::isfinite(cand[0].first) ? cand[0].second : kNaN;
  // the first stable interval from K = 0+: walk the edges 0, k1, k2, ..., inf
  double lo = 0.0, k_max = 0.0, theta = kNaN;
  for (std::size_t j = 0; j <= cand.size(); ++j) {
    const double hi = j < cand.size() ? cand[j].first : kInf;
    const double mid = std::isinf(hi) ? (lo == 0.0 ? 1.0 : 2.0 * lo) : 0.5 * (lo + hi);
    const auto [st, dec] = loop.Stable(mid, opt.routh_rel);
    if (!dec) return out;
    if (!st) break;
    k_max = hi;
    theta = j < cand.size() ? cand[j].second : kNaN;
    if (std::isinf(hi)) {
      theta = kNaN;
      break;
    }
    lo = hi;
  }
  if (!(std::isfinite(k_max) && k_max > 0.0)) theta = kNaN;
  if (opt.verify && std::isfinite(k_max) && k_max > 0.0) {
    const auto [s_lo, d_lo] = loop.Stable(k_max * (1.0 - opt.verify_rel), opt.routh_rel);
    const auto [s_hi, d_hi] = loop.Stable(k_max * (1.0 + opt.verify_rel), opt.routh_rel);
    if (!(d_lo && d_hi && s_lo && !s_hi)) return out;
  }
  if (K != nullptr) {
    const auto [st, dec] = loop.Stable(*K, opt.routh_rel);
    if (!dec) return out;
    out.stable_at_k = st;
  }
  out.k_max_N_per_m = k_max;
  out.theta_star_rad = theta;
  out.decided = true;
  return out;
}

double Pi(double theta, double K, double B, double a, double oma, int k, int n, double T) {
  // one sine/cosine pair of theta/2; the other angles by complex products
  const double s = std::sin(0.5 * theta), c2 = std::cos(0.5 * theta);
  const double c = 1.0 - 2.0 * s * s, sn = 2.0 * s * c2;
  const cd ek = Loop::IntPow(cd(c, sn), k);  // e^{jk theta}
  double dk;
  if (theta == 0.0) {
    dk = 2.0 * k + 1.0;
  } else if (theta < 0.1) {
    dk = std::sin((k + 0.5) * theta) / s;  // the product below loses relative accuracy here
  } else {
    dk = Mul(ek, cd(c2, s)).imag() / s;
  }
  const double spring = 0.5 * T * K * dk;
  cd hn = 1.0;
  if (n > 0) hn = Loop::IntPow(Div(cd(oma, 0.0), cd(1.0 - a * c, a * sn)), n);
  const double damper = B * Mul(std::conj(Mul(ek, cd(c, sn))), hn).real();
  return spring - damper;
}

}  // namespace

void OffsetPlant::Validate() const {
  std::ostringstream msg;
  if (!(period_s > 0.0) || !std::isfinite(period_s)) {
    msg << "sample period T must be positive and finite, got " << period_s << " s";
    throw std::invalid_argument(msg.str());
  }
  if (!(gain != 0.0) || !std::isfinite(gain)) {
    msg << "plant gain must be finite and non-zero, got " << gain << " m/N";
    throw std::invalid_argument(msg.str());
  }
  if (pole_offsets.size() <= zero_offsets.size()) {
    msg << "the plant must be strictly proper: " << pole_offsets.size() << " pole(s) and "
        << zero_offsets.size() << " zero(s); give more pole offsets than zero offsets";
    throw std::invalid_argument(msg.str());
  }
  for (const auto* v : {&zero_offsets, &pole_offsets})
    for (const cd& x : *v)
      if (!std::isfinite(x.real()) || !std::isfinite(x.imag())) {
        msg << "plant offsets must be finite, got " << x.real() << (x.imag() < 0 ? "" : "+")
            << x.imag() << "j";
        throw std::invalid_argument(msg.str());
      }
}

void BoundaryOptions::Validate() const {
  std::ostringstream msg;
  if (polish_steps < 0) {
    msg << "polish_steps must be >= 0, got " << polish_steps;
  } else if (!(verify_rel > 0.0 && verify_rel < 1.0)) {
    msg << "verify_rel must be in (0, 1), got " << verify_rel;
  } else if (!(real_root_rel > 0.0)) {
    msg << "real_root_rel must be positive, got " << real_root_rel;
  } else if (!(routh_rel > 0.0)) {
    msg << "routh_rel must be positive, got " << routh_rel;
  } else if (max_degree < 1) {
    msg << "max_degree must be >= 1, got " << max_degree;
  } else {
    return;
  }
  throw std::invalid_argument(msg.str());
}

}  // namespace hapticrig::analysis

namespace hapticrig::analysis {

std::vector<std::complex<double>> PolynomialRoots(const std::vector<double>& c) {
  std::size_t d = c.size();
  while (d > 0 && c[d - 1] == 0.0) --d;
  if (d == 0) throw std::invalid_argument("PolynomialRoots: the polynomial is identically zero");
  for (std::size_t i = 0; i < d; ++i)
    if (!std::isfinite(c[i])) {
      std::ostringstream msg;
      msg << "PolynomialRoots: coefficient " << i << " is not finite (" << c[i] << ")";
      throw std::invalid_argument(msg.str());
    }
  // descending: c[d-1], ..., c[0]
  std::vector<double> desc(c.rend() - static_cast<std::ptrdiff_t>(d), c.rend());
  std::vector<cd> out;
  if (!RootsDescending(desc.data(), static_cast<int>(d) - 1, out))
    throw std::runtime_error("PolynomialRoots: the eigenvalue iteration did not converge");
  return out;
}

void UncoupledBoundaries(const OffsetPlant& plant, int delay_samples, int filter_order,
                         const double* B_Ns_per_m, const double* one_minus_a,
                         const double* K_N_per_m, std::size_t rows,
                         const BoundaryOptions& options, UncoupledBoundary* out) {
  plant.Validate();
  options.Validate();
  if (delay_samples < 0) {
    throw std::invalid_argument("delay k must be >= 0 samples, got " +
                                std::to_string(delay_samples));
  }
  if (filter_order < 0) {
    throw std::invalid_argument("filter order n must be >= 0 (0 = no filter), got " +
                                std::to_string(filter_order));
  }
  detail::ParallelFor(rows, options.threads, [&](std::size_t begin, std::size_t end) {
    std::vector<std::pair<double, double>> cand;
    std::vector<cd> lam;
    std::vector<double> S, desc;
    Loop loop(plant, delay_samples, filter_order);
    for (std::size_t i = begin; i < end; ++i) {
      const double oma = filter_order > 0 ? one_minus_a[i] : 1.0;
      if (!std::isfinite(B_Ns_per_m[i]) || !(oma > 0.0 && oma <= 1.0)) {
        out[i] = UncoupledBoundary{0.0, kNaN, kInf, kNaN, false, false};
        continue;
      }
      loop.Reset(B_Ns_per_m[i], oma);
      out[i] = BoundaryOf(loop, K_N_per_m ? K_N_per_m + i : nullptr, options, cand, lam, S, desc);
    }
  });
}

void PassivitySups(double period_s, int delay_samples, int filter_order,
                   const double* K_N_per_m, const double* B_Ns_per_m, const double* a,
                   const double* one_minus_a, std::size_t rows,
                   const std::vector<double>& theta_grid, double* sup_Ns_per_m, int threads) {
  const int G = static_cast<int>(theta_grid.size());
  if (G < 3) throw std::invalid_argument("the passivity theta grid needs at least 3 points");
  if (!(period_s > 0.0)) {
    throw std::invalid_argument("sample period T must be positive, got " +
                                std::to_string(period_s) + " s");
  }
  if (delay_samples < 0 || filter_order < 0) {
    throw std::invalid_argument("delay k and filter order n must be >= 0");
  }
  const int k = delay_samples, n = filter_order;
  const double T = period_s;
  // the row-independent parts on the grid
  std::vector<double> half_dk(G);
  std::vector<cd> emj(G), emjk1(G);
  for (int g = 0; g < G; ++g) {
    const double th = theta_grid[g];
    const double s = std::sin(0.5 * th);
    const double dk = th == 0.0 ? 2.0 * k + 1.0 : std::sin((k + 0.5) * th) / (s == 0.0 ? 1.0 : s);
    half_dk[g] = 0.5 * T * dk;
    emj[g] = std::polar(1.0, -th);
    emjk1[g] = std::polar(1.0, -(k + 1) * th);
  }
  constexpr int kCandidates = 3, kParabolaSteps = 12;
  detail::ParallelFor(rows, threads, [&](std::size_t begin, std::size_t end) {
  std::vector<double> vals(G), score(G);
  for (std::size_t r = begin; r < end; ++r) {
    const double K = K_N_per_m[r], B = B_Ns_per_m[r];
    const double ar = n > 0 ? a[r] : 0.0, omar = n > 0 ? one_minus_a[r] : 1.0;
    double best = -kInf;
    for (int g = 0; g < G; ++g) {
      cd hn = 1.0;
      if (n > 0) hn = Loop::IntPow(Div(cd(omar, 0.0), 1.0 - ar * emj[g]), n);
      vals[g] = half_dk[g] * K - B * Mul(emjk1[g], hn).real();
      best = std::max(best, vals[g]);
    }
    for (int g = 0; g < G; ++g) {
      const bool left = g == 0 || vals[g] >= vals[g - 1];
      const bool right = g == G - 1 || vals[g] >= vals[g + 1];
      score[g] = (left && right) ? vals[g] : -kInf;
    }
    auto f = [&](double th) { return Pi(th, K, B, ar, omar, k, n, T); };
    double refined = -kInf;
    for (int c = 0; c < kCandidates; ++c) {
      int idx = 0;
      for (int g = 1; g < G; ++g)
        if (score[g] > score[idx]) idx = g;
      if (!std::isfinite(score[idx])) break;
      score[idx] = -kInf;
      const int mid = std::clamp(idx, 1, G - 2);
      detail::ParabolicBracket br{theta_grid[mid - 1], theta_grid[mid], theta_grid[mid + 1],
                                  vals[mid - 1],       vals[mid],       vals[mid + 1]};
      detail::RefineParabolicMaximum(br, f, kParabolaSteps, true);
      refined = std::max(refined, std::max(std::max(br.f0, br.f1), br.f2));
    }
    sup_Ns_per_m[r] = std::max(best, refined);
  }
  });
}

}  // namespace hapticrig::analysis
