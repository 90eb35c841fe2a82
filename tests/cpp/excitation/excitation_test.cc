// Excitation signals and the lockstep excitation run (excitation.h), driven
// through the Device interface of the reference frictional mass.
#include "hapticrig/excitation/excitation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "../sysid/reference_mass.h"

namespace hapticrig::sysid {
namespace {

constexpr double kT = 0.001;

// Every signal stays within ±A, starts and ends at zero (taper), and has the
// requested length (the high band off: it is checked below).
TEST(ExcitationSignal, BoundedTaperedAndOfTheRequestedLength) {
  for (ExcitationKind kind : {ExcitationKind::kChirp, ExcitationKind::kMultisine, ExcitationKind::kPrbs}) {
    ExcitationOptions o;
    o.high_band_amplitude_N = 0.0;
    o.kind = kind;
    o.amplitude_N = 0.3;
    const std::vector<double> u = ExcitationSignal(o, kT);
    ASSERT_EQ(u.size(), 10000u) << ToString(kind);
    double peak = 0.0;
    for (double v : u) peak = std::max(peak, std::abs(v));
    EXPECT_LE(peak, 0.3 + 1e-12) << ToString(kind);
    EXPECT_GT(peak, 0.25) << ToString(kind);
    EXPECT_NEAR(u.front(), 0.0, 1e-12) << ToString(kind);
    EXPECT_LT(std::abs(u.back()), 1e-3) << ToString(kind);
  }
}

// A linear chirp from f0 to f1 over D has (f0 + f1)/2 · D cycles, i.e.
// (f0 + f1) D sign changes; a logarithmic one (f1 - f0) D / ln(f1/f0) cycles.
TEST(ExcitationSignal, ChirpSweepsTheBand) {
  ExcitationOptions o;
  o.high_band_amplitude_N = 0.0;
  o.taper_s = 0.0;
  o.f_start_Hz = 2.0;
  o.f_stop_Hz = 20.0;
  auto crossings = [](const std::vector<double>& u) {
    int n = 0;
    for (std::size_t k = 1; k < u.size(); ++k) n += (u[k - 1] < 0) != (u[k] < 0);
    return n;
  };
  o.logarithmic_sweep = false;
  EXPECT_NEAR(crossings(ExcitationSignal(o, kT)), 2 * 11.0 * 10.0, 2);
  o.logarithmic_sweep = true;
  EXPECT_NEAR(crossings(ExcitationSignal(o, kT)), 2 * 18.0 * 10.0 / std::log(10.0), 2);
}

// PRBS takes only the two levels ±A (away from the taper) and switches on its clock.
TEST(ExcitationSignal, PrbsIsTwoLevel) {
  ExcitationOptions o;
  o.high_band_amplitude_N = 0.0;
  o.kind = ExcitationKind::kPrbs;
  o.taper_s = 0.0;
  o.f_stop_Hz = 50.0;  // 20-sample bits
  const std::vector<double> u = ExcitationSignal(o, kT);
  int switches = 0;
  for (std::size_t k = 0; k < u.size(); ++k) {
    EXPECT_DOUBLE_EQ(std::abs(u[k]), o.amplitude_N);
    if (k > 0 && u[k] != u[k - 1]) {
      ++switches;
      EXPECT_EQ(k % 20, 0u);
    }
  }
  EXPECT_GT(switches, 150);  // a maximal-length sequence switches about every other bit
}

// The default high band (issue 14) adds an exponential chirp of 2 N from
// 20 Hz to 0.25/T = 250 Hz: the signal minus the base chirp is that sweep,
// (f1 - f0) D / ln(f1/f0) cycles, and the sum stays within A + A_high.
TEST(ExcitationSignal, HighBandAddsAChirpToAQuarterOfTheRate) {
  ExcitationOptions o;
  o.taper_s = 0.0;
  ExcitationOptions base = o;
  base.high_band_amplitude_N = 0.0;
  const std::vector<double> u = ExcitationSignal(o, kT), b = ExcitationSignal(base, kT);
  int crossings = 0;
  double peak = 0.0, peak_hb = 0.0;
  for (std::size_t k = 0; k < u.size(); ++k) {
    const double hb = u[k] - b[k];
    if (k > 0) crossings += ((u[k - 1] - b[k - 1]) < 0) != (hb < 0);
    peak = std::max(peak, std::abs(u[k]));
    peak_hb = std::max(peak_hb, std::abs(hb));
  }
  EXPECT_NEAR(crossings, 2 * 230.0 * 10.0 / std::log(12.5), 3);
  EXPECT_NEAR(peak_hb, 2.0, 1e-3);
  EXPECT_LE(peak, o.amplitude_N + 2.0 + 1e-12);
  o.high_band_stop_Hz = 600.0;
  try {
    ExcitationSignal(o, kT);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("high_band_stop_Hz = 600 Hz is above the Nyquist"),
              std::string::npos)
        << e.what();
  }
}

TEST(ExcitationSignal, BadOptionsNameTheField) {
  ExcitationOptions o;
  o.f_start_Hz = 30.0;
  try {
    ExcitationSignal(o, kT);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("f_stop_Hz > f_start_Hz, got 30 .. 20 Hz"), std::string::npos) << e.what();
  }
  o = ExcitationOptions{};
  o.f_stop_Hz = 600.0;
  try {
    ExcitationSignal(o, kT);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("above the Nyquist frequency 500 Hz"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ExcitationKindFromString("sine"), std::invalid_argument);
}

// The recorded force is what was commanded: excitation plus the centring
// spring on the measured position, so the fit sees the centring too.
TEST(RunExcitation, RecordsCommandedForceIncludingCentring) {
  test::ReferenceMassParameters p;
  test::ReferenceMassDevice device(p);
  ExcitationOptions o;
  o.trials = 2;
  o.duration_s = 3.0;
  o.centring_stiffness_N_per_m = 2.0;
  const ExcitationRun run = RunExcitation(device, o);
  ASSERT_EQ(run.records.size(), 2u);
  EXPECT_TRUE(run.summary.usable);
  EXPECT_EQ(device.state(), LifecycleState::kInactive);  // deactivated at the end
  const std::vector<double> u = ExcitationSignal(o, kT);
  const double x_ref = run.records[0].position_m[0];
  for (const auto& r : run.records) {
    // 3 s of signal, then the default breakaway cycles (4 of 0.8 s).
    ASSERT_EQ(r.time_s.size(), 3000u + 4u * 800u);
    EXPECT_DOUBLE_EQ(r.delta_m, p.delta_m);
    EXPECT_DOUBLE_EQ(r.period_s, kT);
    for (std::size_t k = 0; k < u.size(); ++k) {
      EXPECT_NEAR(r.force_N[k], u[k] - 2.0 * (r.position_m[k] - x_ref), 1e-12);
    }
  }
  EXPECT_GT(run.summary.peak_excursion_m, 0.005);
  // Every breakaway ramp moved the handle (a Coulomb mass breaks away at c).
  EXPECT_EQ(run.summary.breakaway_misses, 0);
  ASSERT_EQ(run.summary.breakaway_forces_N.size(), 8u);
  for (double f : run.summary.breakaway_forces_N) EXPECT_GT(f, p.c_N);
}

TEST(RunExcitation, LeavingThePositionRangeStopsWithAnError) {
  test::ReferenceMassParameters p;
  p.c_N = 0.0;
  test::ReferenceMassDevice device(p);
  ExcitationOptions o;
  o.f_start_Hz = 0.5;  // large low-frequency motion
  o.centring_stiffness_N_per_m = 0.0;
  o.position_range_m = 0.01;
  try {
    RunExcitation(device, o);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("left the position range ±0.01 m"), std::string::npos) << e.what();
  }
  EXPECT_EQ(device.state(), LifecycleState::kInactive);
}

}  // namespace
}  // namespace hapticrig::sysid
