// The fit's segment simulation (output_error_model.h).
#include "hapticrig/sysid/output_error_model.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include <ceres/jet.h>

namespace hapticrig::sysid {
namespace {

constexpr double kT = 0.001;

// Without damping or friction the update is exact for a ZOH force: a mass
// under piecewise-constant force F_k follows x(t) = x0 + v0 t + Σ parabolas.
TEST(OutputErrorModel, FrictionlessMassMatchesPiecewiseParabolaExactly) {
  const int n = 200;
  std::vector<double> force(n + 2);
  for (int k = 0; k < n + 2; ++k) force[k] = std::sin(0.05 * k) + 0.3;
  const double theta[3] = {0.094, 0.0, 0.0};
  const double state[2] = {0.01, -0.2};
  std::vector<double> x(n);
  SimulateSegment<double>(theta, 0.0, state, force.data(), 1, n, 3, kT, 1e-3, x.data());
  double xr = state[0], vr = state[1];
  for (int i = 0; i < n; ++i) {
    EXPECT_NEAR(x[i], xr, 1e-13) << "sample " << i;
    const double a = force[1 + i] / theta[0];
    xr += vr * kT + 0.5 * a * kT * kT;
    vr += a * kT;
  }
}

// With viscous damping only, the model converges to the exact exponential
// response at second order in h = T/S (Heun): halving h quarters the error.
TEST(OutputErrorModel, ViscousDampingErrorIsSecondOrderInSubstep) {
  const int n = 500;
  std::vector<double> force(n + 2, 0.5);
  const double m = 0.094, b = 5.0;  // fast decay (b/m = 53 1/s) to make the error visible
  const double theta[3] = {m, b, 0.0};
  const double state[2] = {0.0, 0.3};
  auto exact = [&](double t) {
    const double vinf = 0.5 / b, tau = m / b;
    return vinf * t + (0.3 - vinf) * tau * (1.0 - std::exp(-t / tau));
  };
  double err[2];
  for (int s = 0; s < 2; ++s) {
    std::vector<double> x(n);
    SimulateSegment<double>(theta, 0.0, state, force.data(), 1, n, 2 << s, kT, 1e-3, x.data());
    err[s] = std::abs(x[n - 1] - exact((n - 1) * kT));
  }
  EXPECT_NEAR(err[0] / err[1], 4.0, 0.1);
}

// An integer delay τ = d uses F_{k-d}; a fractional τ interpolates so that
// x̂ is continuous in τ (from τ = 2 - 1e-9 to τ = 2 the output changes by ~0).
TEST(OutputErrorModel, DelayShiftsTheInputAndIsContinuousInTau) {
  const int n = 100;
  std::vector<double> force(n + 10);
  for (std::size_t k = 0; k < force.size(); ++k) force[k] = std::cos(0.3 * k);
  const double theta[3] = {0.1, 0.1, 0.0};
  const double state[2] = {0.0, 0.0};
  std::vector<double> delayed(n), shifted(n), below(n);
  SimulateSegment<double>(theta, 2.0, state, force.data(), 5, n, 4, kT, 1e-3, delayed.data());
  SimulateSegment<double>(theta, 0.0, state, force.data(), 3, n, 4, kT, 1e-3, shifted.data());
  SimulateSegment<double>(theta, 2.0 - 1e-9, state, force.data(), 5, n, 4, kT, 1e-3, below.data());
  for (int i = 0; i < n; ++i) {
    EXPECT_DOUBLE_EQ(delayed[i], shifted[i]);
    EXPECT_NEAR(below[i], delayed[i], 1e-12);
  }
}

// Smoothed friction stops a sliding mass: with F = 0, v0 > 0 and c > 0 the
// model velocity decays to |v| < ε and the position stops growing.
TEST(OutputErrorModel, SmoothedFrictionStopsTheMassWithoutChatter) {
  const int n = 400;
  std::vector<double> force(n + 2, 0.0);
  const double m = 0.094, c = 0.11, eps = 2.0 * c * (kT / 4) / (2 * m);
  const double theta[3] = {m, 0.0, c};
  const double state[2] = {0.0, 0.1};
  std::vector<double> x(n), v(n);
  SimulateSegment<double>(theta, 0.0, state, force.data(), 1, n, 4, kT, eps, x.data(), v.data());
  // Sliding phase lasts m v0 / c = 85 ms.
  EXPECT_LT(std::abs(v[n - 1]), eps);
  for (int i = 150; i < n; ++i) EXPECT_GE(v[i], 0.0) << "chatter at sample " << i;
  EXPECT_NEAR(x[n - 1], m * 0.1 * 0.1 / (2 * c), 2e-5);  // stopping distance m v0² / (2c)
}

// Autodiff through the simulation agrees with central differences.
TEST(OutputErrorModel, JetDerivativesMatchFiniteDifferences) {
  using J = ceres::Jet<double, 6>;
  const int n = 80;
  std::vector<double> force(n + 10);
  for (std::size_t k = 0; k < force.size(); ++k) force[k] = 0.4 * std::sin(0.2 * k);
  const double p0[6] = {0.094, 0.1, 0.11, 1.3, 0.001, 0.05};  // m b c τ x0 v0
  J th[3] = {J(p0[0], 0), J(p0[1], 1), J(p0[2], 2)};
  J tau(p0[3], 3);
  J st[2] = {J(p0[4], 4), J(p0[5], 5)};
  std::vector<J> xj(n);
  const double eps = 0.02;
  SimulateSegment<J>(th, tau, st, force.data(), 4, n, 4, kT, eps, xj.data());
  for (int p = 0; p < 6; ++p) {
    double hi[6], lo[6];
    std::copy(p0, p0 + 6, hi);
    std::copy(p0, p0 + 6, lo);
    const double h = 1e-6 * std::max(1.0, std::abs(p0[p]));
    hi[p] += h;
    lo[p] -= h;
    std::vector<double> xh(n), xl(n);
    SimulateSegment<double>(hi, hi[3], hi + 4, force.data(), 4, n, 4, kT, eps, xh.data());
    SimulateSegment<double>(lo, lo[3], lo + 4, force.data(), 4, n, 4, kT, eps, xl.data());
    const double fd = (xh[n - 1] - xl[n - 1]) / (2 * h);
    EXPECT_NEAR(xj[n - 1].v[p], fd, 1e-6 * std::max(1.0, std::abs(fd))) << "parameter " << p;
  }
}

}  // namespace
}  // namespace hapticrig::sysid
