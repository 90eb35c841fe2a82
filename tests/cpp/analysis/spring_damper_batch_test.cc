// The batch kernel of the spring-damper classification (spring_damper_batch.h)
// against independent closed forms and z-domain pole checks.
#include "hapticrig/analysis/spring_damper_batch.h"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <stdexcept>
#include <string>
#include <vector>

namespace hapticrig::analysis {
namespace {

using cd = std::complex<double>;

// ZOH equivalent of 1/(m s^2 + b s) in offsets W = z - 1 (closed form, as plant.py).
OffsetPlant MassDamper(double m, double b, double T) {
  const double beta = b / m, x = beta * T;
  const double g = -std::expm1(-x) / beta;
  const double h = (T - g) / beta;
  const double e11 = std::expm1(-x);
  const double b1 = h / m, g0 = g * (g / m) - e11 * b1;
  return OffsetPlant{T, b1, {cd(-g0 / b1)}, {cd(0.0), cd(e11)}};
}

std::vector<double> PolyMul(const std::vector<double>& a, const std::vector<double>& b) {
  std::vector<double> out(a.size() + b.size() - 1, 0.0);
  for (std::size_t i = 0; i < a.size(); ++i)
    for (std::size_t j = 0; j < b.size(); ++j) out[i + j] += a[i] * b[j];
  return out;
}

// Largest |pole| of 1 + G Q in the z-domain, built independently of the kernel:
// den (z - a)^n z^(k+e) + num [(B/T)(1-a)^n (z - 1) z^(n-1+e) + K (z - a)^n z^e] (ascending).
double SpectralRadius(const OffsetPlant& p, int k, int n, double K, double B, double a) {
  const int e = n == 0 ? 1 : 0;
  std::vector<double> den{1.0}, num{p.gain};
  for (const cd& q : p.pole_offsets) den = PolyMul(den, {-(1.0 + q.real()), 1.0});
  for (const cd& q : p.zero_offsets) num = PolyMul(num, {-(1.0 + q.real()), 1.0});
  std::vector<double> fa{1.0}, zpow{1.0};
  for (int i = 0; i < n; ++i) fa = PolyMul(fa, {-a, 1.0});
  auto zp = [](int j) {
    std::vector<double> v(j + 1, 0.0);
    v[j] = 1.0;
    return v;
  };
  std::vector<double> t1 = PolyMul(PolyMul(den, fa), zp(k + e));
  std::vector<double> t2 = PolyMul(num, PolyMul({-1.0, 1.0}, zp(n - 1 + e)));
  const double c2 = B / p.period_s * std::pow(1.0 - a, n);
  std::vector<double> t3 = PolyMul(num, PolyMul(fa, zp(e)));
  std::vector<double> c(std::max({t1.size(), t2.size(), t3.size()}), 0.0);
  for (std::size_t i = 0; i < t1.size(); ++i) c[i] += t1[i];
  for (std::size_t i = 0; i < t2.size(); ++i) c[i] += c2 * t2[i];
  for (std::size_t i = 0; i < t3.size(); ++i) c[i] += K * t3[i];
  double rho = 0.0;
  for (const cd& z : PolynomialRoots(c)) rho = std::max(rho, std::abs(z));
  return rho;
}

TEST(PolynomialRoots, FindsTheRootsOfAKnownProduct) {
  // (s + 1)(s + 2)(s^2 + 1) = s^4 + 3 s^3 + 3 s^2 + 3 s + 2
  auto r = PolynomialRoots({2.0, 3.0, 3.0, 3.0, 1.0});
  ASSERT_EQ(r.size(), 4u);
  std::vector<cd> want{cd(-1, 0), cd(-2, 0), cd(0, 1), cd(0, -1)};
  for (const cd& w : want) {
    double best = 1e300;
    for (const cd& x : r) best = std::min(best, std::abs(x - w));
    EXPECT_LT(best, 1e-12) << w;
  }
  EXPECT_THROW(PolynomialRoots({0.0, 0.0}), std::invalid_argument);
}

TEST(UncoupledBoundaries, KMaxIsWhereAPoleLeavesTheUnitCircle) {
  // Example device (m = 0.25 kg, b = 0.5 Ns/m, T = 1 ms, 3 samples of delay): at
  // K_max (1 - 1e-6) every pole of the z-domain characteristic polynomial is inside
  // |z| = 1, at K_max (1 + 1e-6) one is outside, for filtered and unfiltered laws.
  const OffsetPlant p = MassDamper(0.25, 0.5, 1e-3);
  const int k = 3;
  struct Case {
    double B, f0;
    int n;
  };
  for (const Case& c : {Case{0.0, 0.0, 0}, Case{2.0, 0.0, 0}, Case{5.26, 50.0, 3},
                        Case{14.7, 80.0, 4}, Case{1.0, 400.0, 1}}) {
    const double a = c.n ? std::exp(-2 * M_PI * c.f0 * 1e-3) : 0.0;
    const double oma = c.n ? -std::expm1(-2 * M_PI * c.f0 * 1e-3) : 1.0;
    UncoupledBoundary out;
    analysis::UncoupledBoundaries(p, k, c.n, &c.B, &oma, nullptr, 1, BoundaryOptions{}, &out);
    ASSERT_TRUE(out.decided) << c.B << " " << c.n;
    ASSERT_GT(out.k_max_N_per_m, 0.0);
    EXPECT_LT(SpectralRadius(p, k, c.n, out.k_max_N_per_m * (1 - 1e-6), c.B, a), 1.0);
    EXPECT_GT(SpectralRadius(p, k, c.n, out.k_max_N_per_m * (1 + 1e-6), c.B, a), 1.0);
    EXPECT_GT(out.theta_star_rad, 0.0);
    EXPECT_LE(out.theta_star_rad, M_PI);
  }
}

TEST(UncoupledBoundaries, StabilityAtKAgreesWithThePoles) {
  const OffsetPlant p = MassDamper(0.094, 0.1, 1e-3);
  const double B = 3.0, f0 = 60.0;
  const double a = std::exp(-2 * M_PI * f0 * 1e-3), oma = 1.0 - a;
  for (double K : {10.0, 300.0, 900.0, 3000.0, 20000.0}) {
    UncoupledBoundary out;
    UncoupledBoundaries(p, 1, 2, &B, &oma, &K, 1, BoundaryOptions{}, &out);
    ASSERT_TRUE(out.decided);
    EXPECT_EQ(out.stable_at_k, SpectralRadius(p, 1, 2, K, B, a) < 1.0) << K;
  }
}

TEST(UncoupledBoundaries, ACancellingPoleZeroPairLeavesTheBoundary) {
  // G (W + 0.5)/(W + 0.5): the same loop, one more (fixed, stable) pole at z = 0.5,
  // so the generic-plant path gives the same K_max and w*.
  OffsetPlant p = MassDamper(0.25, 0.5, 1e-3);
  OffsetPlant q = p;
  q.zero_offsets.push_back(cd(-0.5));
  q.pole_offsets.push_back(cd(-0.5));
  const double B = 5.26, oma = -std::expm1(-2 * M_PI * 50.0 * 1e-3);
  UncoupledBoundary a, b;
  UncoupledBoundaries(p, 3, 3, &B, &oma, nullptr, 1, BoundaryOptions{}, &a);
  UncoupledBoundaries(q, 3, 3, &B, &oma, nullptr, 1, BoundaryOptions{}, &b);
  ASSERT_TRUE(a.decided && b.decided);
  EXPECT_NEAR(b.k_max_N_per_m / a.k_max_N_per_m, 1.0, 1e-9);
  EXPECT_NEAR(b.theta_star_rad / a.theta_star_rad, 1.0, 1e-9);
}

TEST(UncoupledBoundaries, RefusesBadSettingsNamingThem) {
  OffsetPlant p = MassDamper(0.25, 0.5, 1e-3);
  const double B = 1.0, oma = 0.5;
  UncoupledBoundary out;
  try {
    UncoupledBoundaries(p, -1, 1, &B, &oma, nullptr, 1, BoundaryOptions{}, &out);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("delay k must be >= 0 samples, got -1"), std::string::npos);
  }
  p.pole_offsets.pop_back();
  try {
    UncoupledBoundaries(p, 3, 1, &B, &oma, nullptr, 1, BoundaryOptions{}, &out);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("strictly proper: 1 pole(s) and 1 zero(s)"),
              std::string::npos);
  }
}

TEST(PassivitySups, TheUndampedSpringPeaksAtThetaZero) {
  // B = 0, no filter: Pi(theta) = (T/2) K sin((k + 1/2) theta)/sin(theta/2), whose
  // supremum is (T/2) K (2k + 1) at theta = 0 (Eq. 13 of the paper).
  std::vector<double> grid;
  for (int i = 0; i <= 200; ++i) grid.push_back(M_PI * i / 200.0);
  const double K = 800.0, B = 0.0, a = 0.0, oma = 1.0;
  double sup = 0.0;
  PassivitySups(1e-3, 3, 0, &K, &B, &a, &oma, 1, grid, &sup);
  EXPECT_NEAR(sup, 0.5e-3 * K * 7.0, 1e-12);
  // a pure damper with no delay and no filter: Pi = -B Re e^{-j theta} = -B cos theta,
  // largest at theta = pi: +B
  const double K0 = 0.0, B1 = 2.0;
  PassivitySups(1e-3, 0, 0, &K0, &B1, &a, &oma, 1, grid, &sup);
  EXPECT_NEAR(sup, 2.0, 1e-12);
}

}  // namespace
}  // namespace hapticrig::analysis
