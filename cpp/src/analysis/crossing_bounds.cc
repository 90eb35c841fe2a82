#include "hapticrig/analysis/crossing_bounds.h"

#include "parabolic_bracket.h"
#include "parallel_for.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <stdexcept>
#include <string>

namespace hapticrig::analysis {
namespace {

using cd = std::complex<double>;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInflate = 1e-9;

inline cd Div(cd a, cd b) {
  const double d = b.real() * b.real() + b.imag() * b.imag();
  return {(a.real() * b.real() + a.imag() * b.imag()) / d,
          (a.imag() * b.real() - a.real() * b.imag()) / d};
}
inline cd Pow(cd x, int n) {
  cd out = 1.0;
  for (int i = 0; i < n; ++i) out *= x;
  return out;
}

struct ArcBounds {
  double A_s, dA_s, C_s, dC_th, dC_a;
};

class Box {
 public:
  Box(const RigidOffsetPlant& p, int k, int n, double alo, double ahi)
      : p_(p), k_(k), n_(n), T_(p.period_s), alo_(alo), ahi_(ahi) {}

  // sup bounds on |theta - tc| <= dth, a in [alo, ahi] (nan when a distance bound fails)
  ArcBounds Bounds(double tc, double dth) const { return BoundsAt(std::polar(1.0, tc), dth); }

  // Bounds, A and C at one frequency from one sine/cosine pair (and sin(theta/2))
  struct Point {
    ArcBounds b;
    cd A, C;
  };
  Point At(double t, double dth, double a) const { return AtArc(Arc(t, dth), a); }

  // The box-independent part of At: the arc's point, the plant's A = z^k/G there and
  // the bounds of |A|, |dA/dtheta| on the arc (one table serves every box of a call)
  struct ArcPlant {
    cd zc, A, D;
    double dth, w_s, A_s, dA_s;
  };
  // (without plant_bounds, A_s and dA_s are left NaN: for points whose |A| bounds
  // are not used)
  ArcPlant Arc(double t, double dth, bool plant_bounds = true) const {
    const double sh = std::sin(0.5 * t);
    ArcPlant g;
    g.zc = cd(std::cos(t), std::sin(t));
    g.dth = dth;
    if (plant_bounds) {
      PlantBounds(g.zc, dth, g.w_s, g.A_s, g.dA_s);
    } else {
      g.w_s = std::abs(g.zc - 1.0) + dth;
      g.A_s = g.dA_s = kNaN;
    }
    const cd W(-2.0 * sh * sh, g.zc.imag());
    g.A = Pow(g.zc, k_) * Inverse(W);
    g.D = (1.0 - Div(1.0, g.zc)) / T_;
    return g;
  }
  Point AtArc(const ArcPlant& g, double a) const {
    Point out;
    out.b.A_s = g.A_s;
    out.b.dA_s = g.dA_s;
    FilterBounds(g.zc, g.dth, g.w_s, out.b);
    out.A = g.A;
    out.C = g.D * Pow(Div((1.0 - a) * g.zc, g.zc - a), n_);
    return out;
  }

  ArcBounds BoundsAt(cd zc, double dth) const {
    ArcBounds b{};
    double w_s;
    PlantBounds(zc, dth, w_s, b.A_s, b.dA_s);
    FilterBounds(zc, dth, w_s, b);
    return b;
  }

  // |W| + dth and the bounds of |A|, |dA/dtheta| on the arc (plant only)
  void PlantBounds(cd zc, double dth, double& w_s_out, double& A_s, double& dA_s) const {
    const cd Wc = zc - 1.0;
    const double w_s = std::abs(Wc) + dth;
    w_s_out = w_s;
    ArcBounds b{};
    if (p_.factored()) {
      // |1/G| and |d(1/G)/dW| from the distances of the arc to the poles and zeros
      double N_s = 1.0, dN_s = 0.0;
      for (const cd& q : p_.pole_offsets) {
        const double u = std::abs(Wc - q) + dth;
        dN_s = dN_s * u + N_s;
        N_s *= u;
      }
      double D_lo = std::abs(p_.gain), rD = 0.0;
      for (const cd& q : p_.zero_offsets) {
        double lo = std::abs(Wc - q) - dth;
        if (!(lo > 0)) lo = kNaN;
        D_lo *= lo;
        rD += 1.0 / lo;
      }
      b.A_s = N_s / D_lo;
      b.dA_s = k_ * b.A_s + dN_s / D_lo + b.A_s * rD;
    } else {
      const double tr = p_.trace_E, det = p_.det_E;
      const double dd = 2.0 * w_s + std::abs(tr);
      const double den_s = std::abs(Wc * Wc - tr * Wc + det) + dd * dth;
      double nm = std::abs(p_.b1 * Wc + p_.g0) - std::abs(p_.b1) * dth;
      if (!(nm > 0)) nm = kNaN;
      b.A_s = den_s / nm;
      b.dA_s = k_ * b.A_s + dd / nm + den_s * std::abs(p_.b1) / (nm * nm);
    }
    A_s = b.A_s;
    dA_s = b.dA_s;
  }

  // the bounds of |C|, |dC/dtheta|, |dC/da| on the arc, a in the box (filter only)
  void FilterBounds(cd zc, double dth, double w_s, ArcBounds& b) const {
    const double ac = 0.5 * (alo_ + ahi_), ha = 0.5 * (ahi_ - alo_);
    double dm = std::abs(zc - ac) - dth - ha;
    if (!(dm > 0)) dm = kNaN;
    const double Hs = (1.0 - alo_) / dm;
    const double dHdth = (1.0 - alo_) * ahi_ / (dm * dm);
    const double dHda = w_s / (dm * dm);
    const double D_s = w_s / T_;
    double Hn1 = 1.0;
    for (int i = 1; i < n_; ++i) Hn1 *= Hs;
    const double Hn = Hn1 * Hs;
    b.C_s = D_s * Hn;
    b.dC_th = Hn / T_ + D_s * n_ * Hn1 * dHdth;
    b.dC_a = D_s * n_ * Hn1 * dHda;
  }

  cd A(double theta) const {
    const double sh = std::sin(0.5 * theta);
    const cd W(-2.0 * sh * sh, std::sin(theta));
    return std::polar(1.0, k_ * theta) * Inverse(W);
  }

  // 1/G at z = 1 + W [N/m]
  cd Inverse(cd W) const {
    if (!p_.factored()) return Div(W * W - p_.trace_E * W + p_.det_E, p_.b1 * W + p_.g0);
    cd out = 1.0 / p_.gain;
    for (const cd& q : p_.pole_offsets) out *= W - q;
    for (const cd& q : p_.zero_offsets) out = Div(out, W - q);
    return out;
  }

  cd C(double theta, double a) const {
    const cd z = std::polar(1.0, theta);
    const cd D = (1.0 - Div(1.0, z)) / T_;
    return D * Pow(Div((1.0 - a) * z, z - a), n_);
  }

 private:
  const RigidOffsetPlant& p_;
  int k_, n_;
  double T_, alo_, ahi_;
};

// The arcs between the fixed edges, box-independent (Box::Arc), for Level's first pass.
std::vector<Box::ArcPlant> BaseArcs(const RigidOffsetPlant& p, int k,
                                    const std::vector<double>& edges) {
  const Box box(p, k, 1, 0.0, 0.0);
  std::vector<Box::ArcPlant> out;
  out.reserve(edges.size() - 1);
  for (std::size_t i = 0; i + 1 < edges.size(); ++i)
    out.push_back(box.Arc(0.5 * (edges[i] + edges[i + 1]), 0.5 * (edges[i + 1] - edges[i])));
  return out;
}

double Level(const RigidOffsetPlant& p, int k, int n, double Blo, double Bhi, double alo,
             double ahi, double U, const std::vector<double>& edges,
             const std::vector<Box::ArcPlant>& base) {
  const double Bc = 0.5 * (Blo + Bhi), hB = 0.5 * (Bhi - Blo);
  const double ac = 0.5 * (alo + ahi), ha = 0.5 * (ahi - alo);
  const double T = p.period_s;
  const Box box(p, k, n, alo, ahi);
  const double Api = box.A(3.14159265358979323846).real();
  const double cpi_lo = 2.0 / T * std::pow((1.0 - ahi) / (1.0 + ahi), n);
  const double cpi_hi = 2.0 / T * std::pow((1.0 - alo) / (1.0 + alo), n);
  const double kpi_lo = -(Api + Bhi * cpi_hi), kpi_hi = -(Api + Blo * cpi_lo);
  double level = 0.0;
  if (kpi_lo <= U) level = std::max(level, kpi_hi * (1 + kInflate));
  const double t0 = 0.5 * edges.front();
  const ArcBounds b0 = box.Bounds(t0, t0);
  const double small = (b0.A_s + Bhi * b0.C_s) * (1 + kInflate);
  if (!(small == small)) return kInf;
  level = std::max(level, small);
  if (!(level < U)) return kInf;
  std::vector<double> lo(edges.begin(), edges.end() - 1), hi(edges.begin() + 1, edges.end());
  std::vector<double> nlo, nhi;
  for (int depth = 0; depth < 5; ++depth) {
    nlo.clear();
    nhi.clear();
    double top_all = 0.0;
    std::size_t blocked = 0;
    bool stuck = false;
    for (std::size_t i = 0; i < lo.size(); ++i) {
      const double tc = 0.5 * (lo[i] + hi[i]), dth = 0.5 * (hi[i] - lo[i]);
      const Box::Point q = depth == 0 ? box.AtArc(base[i], ac) : box.At(tc, dth, ac);
      const ArcBounds& b = q.b;
      const cd Fc = -(q.A + Bc * q.C);
      const double r_box = (hB * b.C_s + Bc * b.dC_a * ha) * (1 + kInflate);
      double r = (b.dA_s + Bc * b.dC_th) * dth * (1 + kInflate) + r_box;
      r += 1e-12 * std::abs(Fc);
      if (!std::isfinite(r)) return kInf;
      const bool hit = std::abs(Fc.imag()) <= r && Fc.real() - r <= U;
      if (!hit) continue;
      const double top = Fc.real() + r;
      top_all = std::max(top_all, top);
      if (top >= 0.9 * U) {
        ++blocked;
        // cutting the arc shrinks only the theta part of r: when the box part alone
        // keeps the disk on the real axis near U, only a smaller box can help
        if (std::abs(Fc.imag()) <= 2.0 * r_box && Fc.real() + r_box >= 0.9 * U) {
          stuck = true;
          continue;
        }
        for (int c = 0; c < 8; ++c) {
          nlo.push_back(lo[i] + (hi[i] - lo[i]) * c / 8.0);
          nhi.push_back(lo[i] + (hi[i] - lo[i]) * (c + 1) / 8.0);
        }
      } else {
        level = std::max(level, top);
      }
    }
    if (blocked == 0) return std::max(level, top_all);
    if (stuck || depth == 4 || blocked > 2000) return top_all >= U ? kInf : std::max(level, top_all);
    lo.swap(nlo);
    hi.swap(nhi);
  }
  return kInf;
}


// Box-independent values at the fixed arc edges.
struct EdgeTable {
  std::vector<cd> z, A, D;     // e^{j theta}, e^{jk theta}/G, (1 - 1/z)/T
  std::vector<double> absW;    // |z - 1|
  EdgeTable(const RigidOffsetPlant& p, int k, const std::vector<double>& edges) {
    const Box box(p, k, 1, 0.0, 0.0);
    for (double e : edges) {
      const cd zc = std::polar(1.0, e);
      z.push_back(zc);
      A.push_back(box.A(e));
      D.push_back((1.0 - Div(1.0, zc)) / p.period_s);
      absW.push_back(std::abs(zc - 1.0));
    }
  }
};

double StabilityUpper(const RigidOffsetPlant& p, int k, int n, double Blo, double Bhi, double alo,
                      double ahi, double theta_c, const std::vector<double>& edges,
                      const EdgeTable& tab) {
  constexpr double kPi = 3.14159265358979323846;
  const double T = p.period_s;
  const double Bc = 0.5 * (Blo + Bhi), hB = 0.5 * (Bhi - Blo);
  const double ac = 0.5 * (alo + ahi), ha = 0.5 * (ahi - alo);
  const Box box(p, k, n, alo, ahi);
  double out = kInf;
  // the crossing at z = -1 (monotone in B and in a)
  const double Api = box.A(kPi).real();
  auto Cpi = [&](double a) { return 2.0 / T * std::pow((1.0 - a) / (1.0 + a), n); };
  const double kpi_hi = -(Api + Blo * Cpi(ahi)), kpi_lo = -(Api + Bhi * Cpi(alo));
  if (kpi_lo > 0) out = kpi_hi * (1 + kInflate);
  // fixed arcs
  const std::size_t G = edges.size();
  std::vector<double> imF(G);
  std::vector<double> ce_imag(G);
  for (std::size_t g = 0; g < G; ++g) {
    // C = D H^n at the centre
    const cd zc = tab.z[g];
    cd Hc = Div((1.0 - ac) * zc, zc - ac), Ce = tab.D[g];
    for (int i = 0; i < n; ++i) Ce *= Hc;
    imF[g] = -(tab.A[g] + Bc * Ce).imag();
    ce_imag[g] = Ce.imag();
  }
  // Im F keeps its sign over the box at edge g: |Im F| beats the radius from the sup
  // of |dC/da| over the box (Box::Bounds at dth = 0); only the edges of a sign change
  // at the centre need it
  auto sure = [&](std::size_t g) {
    const cd zc = tab.z[g];
    double dm = std::abs(zc - ac) - ha;
    if (!(dm > 0)) dm = kNaN;
    const double Hs = (1.0 - alo) / dm;
    double Hn1 = 1.0;
    for (int i = 1; i < n; ++i) Hn1 *= Hs;
    const double w_s = tab.absW[g];
    const double dC_a = (w_s / T) * n * Hn1 * (w_s / (dm * dm));
    const double rad = (hB * std::abs(ce_imag[g]) + Bhi * dC_a * ha) * (1 + kInflate);
    return std::abs(imF[g]) > rad && std::isfinite(rad);
  };
  for (std::size_t g = 0; g + 1 < G; ++g) {
    if ((imF[g] > 0) == (imF[g + 1] > 0) || !(sure(g) && sure(g + 1))) continue;
    const double tc = 0.5 * (edges[g] + edges[g + 1]), dth = 0.5 * (edges[g + 1] - edges[g]);
    const Box::Point q = box.At(tc, dth, ac);
    const ArcBounds& b = q.b;
    const cd Cc = q.C;
    const cd Fc = -(q.A + Bc * Cc);
    double r = b.dA_s * dth + hB * std::abs(Cc.real()) + Bhi * (b.dC_th * dth + b.dC_a * ha);
    r = r * (1 + kInflate) + 1e-12 * std::abs(Fc);
    if (std::isfinite(r) && Fc.real() - r > 0) out = std::min(out, Fc.real() + r);
  }
  if (!(std::isfinite(theta_c) && theta_c > 0 && theta_c < kPi)) return out;
  // brackets around the centre's crossing: symmetric ones that shrink with the box,
  // and wide asymmetric ones for crossings where Im F is flat (near-tangent loci)
  double w1[26], w2[26];
  for (int i = 0; i < 14; ++i) w1[i] = w2[i] = std::ldexp(1.0, -(2 + 2 * i));
  const double a1[3] = {0.75, 0.5, 0.25}, a2[4] = {2.0, 1.0, 0.5, 0.25};
  for (int i = 0; i < 12; ++i) {
    w1[14 + i] = a1[i / 4];
    w2[14 + i] = a2[i % 4];
  }
  const double b_top = Bc + hB;
  // the bound is the least over the certain brackets, whatever their order; the
  // narrowest symmetric ones first give it soonest, so the wider ones stop early
  for (int step = 0; step < 26; ++step) {
    const int w = step < 14 ? 13 - step : step;
    const double t1 = std::max(theta_c * (1 - w1[w]), 1e-12);
    const double t2 = std::min(theta_c * (1 + w2[w]), kPi - 1e-12);
    // the bracket's ends need A, C and the sup of |dC/da| only
    const Box::Point e1 = box.AtArc(box.Arc(t1, 0.0, false), ac);
    const Box::Point e2 = box.AtArc(box.Arc(t2, 0.0, false), ac);
    const double fixed1 = (hB * std::abs(e1.C.imag()) + b_top * e1.b.dC_a * ha) * (1 + kInflate);
    const double fixed2 = (hB * std::abs(e2.C.imag()) + b_top * e2.b.dC_a * ha) * (1 + kInflate);
    const double i1 = -(e1.A + Bc * e1.C).imag(), i2 = -(e2.A + Bc * e2.C).imag();
    const int s1 = (i1 > 0) - (i1 < 0), s2 = (i2 > 0) - (i2 < 0);
    if (!(std::abs(i1) > fixed1 && std::abs(i2) > fixed2 && s1 != s2)) continue;
    constexpr int S = 8;
    const double ds = (t2 - t1) / (2 * S);
    double lo = kInf, hi = -kInf;
    bool finite = true;
    for (int j = 0; j < S; ++j) {
      const double ts = t1 + (t2 - t1) * ((j + 0.5) / S);
      const Box::Point q = box.At(ts, ds, ac);
      const ArcBounds& b = q.b;
      const cd Cs = q.C;
      const cd Fs = -(q.A + Bc * Cs);
      double rs = (b.dA_s * ds + hB * std::abs(Cs.real()) + b_top * (b.dC_th * ds + b.dC_a * ha)) *
                  (1 + kInflate);
      rs += 1e-12 * std::abs(Fs);
      if (!std::isfinite(rs)) {
        finite = false;
        break;
      }
      lo = std::min(lo, Fs.real() - rs);
      hi = std::max(hi, Fs.real() + rs);
      if (hi >= out) break;  // this bracket's bound cannot beat the one held
    }
    if (finite && lo > 0) out = std::min(out, hi);
  }
  return out;
}

}  // namespace

void CrossingFreeLevels(const RigidOffsetPlant& plant, int delay_samples, int filter_order,
                        const double* B_lo, const double* B_hi, const double* a_lo,
                        const double* a_hi, std::size_t boxes, double U_N_per_m,
                        const std::vector<double>& edges, double* level_N_per_m) {
  if (!(plant.period_s > 0.0)) {
    throw std::invalid_argument("sample period T must be positive, got " +
                                std::to_string(plant.period_s) + " s");
  }
  if (delay_samples < 0 || filter_order < 1) {
    throw std::invalid_argument("CrossingFreeLevels needs delay k >= 0 and filter order n >= 1, got k = " +
                                std::to_string(delay_samples) + ", n = " + std::to_string(filter_order));
  }
  if (edges.size() < 2 || !(edges.front() > 0.0)) {
    throw std::invalid_argument("the arc edges need at least 2 ascending values in (0, pi]");
  }
  const std::vector<Box::ArcPlant> base = BaseArcs(plant, delay_samples, edges);
  detail::ParallelFor(boxes, 0, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      level_N_per_m[i] = Level(plant, delay_samples, filter_order, B_lo[i], B_hi[i], a_lo[i],
                               a_hi[i], U_N_per_m, edges, base);
    }
  }, /*min_rows_per_thread=*/8);
}

}  // namespace hapticrig::analysis

namespace hapticrig::analysis {

void StabilityUpperBounds(const RigidOffsetPlant& plant, int delay_samples, int filter_order,
                          const double* B_lo, const double* B_hi, const double* a_lo,
                          const double* a_hi, const double* theta_c, std::size_t boxes,
                          const std::vector<double>& edges, double* upper_N_per_m) {
  if (!(plant.period_s > 0.0)) {
    throw std::invalid_argument("sample period T must be positive, got " +
                                std::to_string(plant.period_s) + " s");
  }
  if (delay_samples < 0 || filter_order < 1) {
    throw std::invalid_argument(
        "StabilityUpperBounds needs delay k >= 0 and filter order n >= 1, got k = " +
        std::to_string(delay_samples) + ", n = " + std::to_string(filter_order));
  }
  if (edges.size() < 2) throw std::invalid_argument("the arc edges need at least 2 values");
  const EdgeTable tab(plant, delay_samples, edges);
  detail::ParallelFor(boxes, 0, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      upper_N_per_m[i] = StabilityUpper(plant, delay_samples, filter_order, B_lo[i], B_hi[i],
                                        a_lo[i], a_hi[i], theta_c[i], edges, tab);
    }
  }, /*min_rows_per_thread=*/8);
}

}  // namespace hapticrig::analysis

namespace hapticrig::analysis {

void PassiveKHighs(double period_s, int delay_samples, int filter_order, double b_Ns_per_m,
                   const std::vector<double>& theta_grid, const std::vector<double>& pk_grid,
                   const double* B_Ns_per_m, const double* a, std::size_t rows,
                   double* value_N_per_m, double* theta_rad) {
  const int G = static_cast<int>(theta_grid.size());
  if (G < 3 || pk_grid.size() != theta_grid.size()) {
    throw std::invalid_argument("PassiveKHighs needs a theta grid of >= 3 points and one pi_K each");
  }
  if (!(period_s > 0.0) || delay_samples < 0 || filter_order < 0) {
    throw std::invalid_argument("PassiveKHighs needs T > 0, delay k >= 0 and filter order n >= 0");
  }
  const int k = delay_samples, n = filter_order;
  const double T = period_s, b = b_Ns_per_m;
  std::vector<cd> emj(G), emjk1(G);
  for (int g = 0; g < G; ++g) {
    emj[g] = std::polar(1.0, -theta_grid[g]);
    emjk1[g] = std::polar(1.0, -(k + 1) * theta_grid[g]);
  }
  auto piB = [n](cd ek1, cd ej, double av) {
    cd h = Div(cd(1.0 - av, 0.0), 1.0 - av * ej), hn = 1.0;
    for (int i = 0; i < n; ++i) hn *= h;
    return -(ek1 * hn).real();
  };
  std::vector<double> vals(G);
  for (std::size_t r = 0; r < rows; ++r) {
    const double B = B_Ns_per_m[r], av = a[r];
    int imin = 0;
    for (int g = 0; g < G; ++g) {
      vals[g] = (b - B * piB(emjk1[g], emj[g], av)) / pk_grid[g];
      if (vals[g] < vals[imin]) imin = g;
    }
    auto f = [&](double t) {
      const double s = std::sin(0.5 * t);
      const double d = t == 0.0 ? 2.0 * k + 1.0 : std::sin((k + 0.5) * t) / s;
      const double pk = 0.5 * T * d;
      return (b - B * piB(std::polar(1.0, -(k + 1) * t), std::polar(1.0, -t), av)) / pk;
    };
    // the minimum of f is the maximum of -f (negation is exact: the same steps)
    const int j = std::clamp(imin, 1, G - 2);
    detail::ParabolicBracket br{theta_grid[j - 1], theta_grid[j], theta_grid[j + 1],
                                -vals[j - 1],      -vals[j],      -vals[j + 1]};
    detail::RefineParabolicMaximum(br, [&](double t) { return -f(t); }, 10, false);
    const double f1 = -br.f1;
    value_N_per_m[r] = std::min(vals[imin], f1);
    theta_rad[r] = f1 <= vals[imin] ? br.x1 : theta_grid[imin];
  }
}

}  // namespace hapticrig::analysis
