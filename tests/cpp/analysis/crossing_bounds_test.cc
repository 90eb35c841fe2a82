// Box bounds of the certified search (crossing_bounds.h) against the exact
// boundary at points of the box (spring_damper_batch.h).
#include "hapticrig/analysis/crossing_bounds.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include "hapticrig/analysis/spring_damper_batch.h"

namespace hapticrig::analysis {
namespace {

struct Plants {
  RigidOffsetPlant rigid;
  OffsetPlant offsets;
};

// ZOH of 1/(m s^2 + b s) (the closed form of analysis/plant.py).
Plants MassDamper(double m, double b, double T) {
  const double beta = b / m, x = beta * T;
  const double g = -std::expm1(-x) / beta, h = (T - g) / beta, e11 = std::expm1(-x);
  const double b1 = h / m, g0 = g * (g / m) - e11 * b1;
  RigidOffsetPlant rigid;
  rigid.period_s = T;
  rigid.b1 = b1;
  rigid.g0 = g0;
  rigid.trace_E = e11;
  rigid.det_E = 0.0;
  return {rigid,
          OffsetPlant{T, b1, {std::complex<double>(-g0 / b1)}, {0.0, std::complex<double>(e11)}}};
}

std::vector<double> Edges() {
  std::vector<double> e;
  for (int i = 0; i <= 120; ++i) e.push_back(1e-7 * std::pow(1e6, i / 120.0));
  for (int i = 1; i <= 300; ++i) e.push_back(0.1 + (M_PI - 0.1) * i / 300.0);
  return e;
}

TEST(StabilityUpperBounds, BoundTheExactKMaxEverywhereInTheBox) {
  // Upper bound of K_max over a box >= K_max at random points inside it (example
  // device, 3 samples of delay), for boxes around the B1 optimum and elsewhere.
  const Plants p = MassDamper(0.25, 0.5, 1e-3);
  const int k = 3;
  const auto edges = Edges();
  std::mt19937_64 rng(16);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int bounded = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const int n = 1 + trial % 4;
    const double Blo = 20.0 * u(rng), Bhi = Blo + 0.01 + 0.2 * u(rng);
    const double flo = std::exp(std::log(500.0) * u(rng)), fhi = flo * (1.0 + 0.05 * u(rng));
    const double alo = std::exp(-2 * M_PI * fhi * 1e-3), ahi = std::exp(-2 * M_PI * flo * 1e-3);
    // the centre's crossing frequency seeds the brackets
    const double Bc = 0.5 * (Blo + Bhi), omac = 1.0 - std::exp(-2 * M_PI * std::sqrt(flo * fhi) * 1e-3);
    UncoupledBoundary c;
    UncoupledBoundaries(p.offsets, k, n, &Bc, &omac, nullptr, 1, BoundaryOptions{}, &c);
    double ub = 0.0;
    StabilityUpperBounds(p.rigid, k, n, &Blo, &Bhi, &alo, &ahi, &c.theta_star_rad, 1, edges, &ub);
    if (std::isfinite(ub)) ++bounded;
    for (int s = 0; s < 5; ++s) {
      const double B = Blo + (Bhi - Blo) * u(rng);
      const double a = alo + (ahi - alo) * u(rng), oma = 1.0 - a;
      UncoupledBoundary r;
      UncoupledBoundaries(p.offsets, k, n, &B, &oma, nullptr, 1, BoundaryOptions{}, &r);
      ASSERT_TRUE(r.decided);
      EXPECT_LE(r.k_max_N_per_m, ub * (1 + 1e-9)) << "n " << n << " B " << B << " a " << a;
    }
  }
  EXPECT_GT(bounded, 30);  // most boxes get a finite bound
}

TEST(CrossingFreeLevels, RefusesBadSettingsNamingThem) {
  const Plants p = MassDamper(0.25, 0.5, 1e-3);
  const double Blo = 1.0, Bhi = 1.1, alo = 0.5, ahi = 0.6;
  double L = 0.0;
  try {
    CrossingFreeLevels(p.rigid, 3, 0, &Blo, &Bhi, &alo, &ahi, 1, 1000.0, Edges(), &L);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("filter order n >= 1, got k = 3, n = 0"),
              std::string::npos);
  }
}

}  // namespace
}  // namespace hapticrig::analysis
