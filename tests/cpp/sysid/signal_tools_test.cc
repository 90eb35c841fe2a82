// Signal utilities of the identification (signal_tools.h).
#include "hapticrig/sysid/signal_tools.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace hapticrig::sysid {
namespace {

// An isolated glitch on a ramp is removed by a 5-point running median: the
// output is off by at most one ramp step in the five windows that contain
// the glitch, and exact elsewhere.
TEST(MedianFilter, RemovesIsolatedGlitchOnRamp) {
  std::vector<double> x(50);
  for (int k = 0; k < 50; ++k) x[k] = 0.1 * k;
  std::vector<double> y = x;
  y[20] += 20.0;
  const std::vector<double> m = MedianFilter(y, 2);
  for (int k = 2; k < 48; ++k) EXPECT_NEAR(m[k], x[k], (k >= 18 && k <= 22) ? 0.1 + 1e-12 : 1e-12) << k;
}

// The Gaussian smoother keeps constants and ramps exactly (also at the ends,
// where its window shrinks symmetrically) and attenuates a Nyquist-rate
// alternation to the level of the kernel truncated at 4σ (~e^-8).
TEST(GaussianSmooth, KeepsRampsAndKillsAlternation) {
  std::vector<double> ramp(100), alt(100);
  for (int k = 0; k < 100; ++k) {
    ramp[k] = 3.0 + 0.5 * k;
    alt[k] = (k % 2) ? 1.0 : -1.0;
  }
  const std::vector<double> r = GaussianSmooth(ramp, 4.0);
  for (int k = 0; k < 100; ++k) EXPECT_NEAR(r[k], ramp[k], 1e-9) << k;
  const std::vector<double> a = GaussianSmooth(alt, 4.0);
  for (int k = 20; k < 80; ++k) EXPECT_LT(std::abs(a[k]), 1e-4) << k;
}

// Autocorrelation within blocks: an alternating sequence has ρ(1) = -1 up to
// the lost products at block edges, ρ(2) = +1 likewise.
TEST(SegmentAutocorrelation, AlternatingSequence) {
  std::vector<double> r(100);
  for (int k = 0; k < 100; ++k) r[k] = (k % 2) ? 1.0 : -1.0;
  const std::vector<double> rho = SegmentAutocorrelation(r, 10, 2);
  ASSERT_EQ(rho.size(), 2u);
  EXPECT_NEAR(rho[0], -0.9, 1e-12);  // 9 of 10 products per block
  EXPECT_NEAR(rho[1], 0.8, 1e-12);
}

TEST(Median, OddAndEmpty) {
  EXPECT_DOUBLE_EQ(Median({3.0, 1.0, 2.0}), 2.0);
  EXPECT_TRUE(std::isnan(Median({})));
}

// Welch PSD (Hann, density scaling): white noise of variance σ² has the
// flat one-sided density 2 σ² T; a tone of amplitude 0.3 at 80 Hz on it is
// the one flagged peak, and the cross-spectrum of y = 2 x is 2 Sxx.
TEST(WelchSpectra, WhiteNoiseLevelToneFlaggedAndCrossSpectrum) {
  const double T = 1e-3;
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g(0.0, 0.5);
  const int n = 20000;
  std::vector<double> x(n), y(n);
  for (int k = 0; k < n; ++k) {
    x[k] = g(rng) + 0.3 * std::sin(2.0 * M_PI * 80.0 * k * T);
    y[k] = 2.0 * x[k];
  }
  const CrossSpectra s = WelchSpectra(x, y, 1024, T);
  std::vector<double> away;
  for (std::size_t i = 0; i < s.sxx.size(); ++i) {
    if (s.frequency_hz[i] > 150.0 && s.frequency_hz[i] < 450.0) away.push_back(s.sxx[i]);
  }
  EXPECT_NEAR(Median(away) / (2.0 * 0.25 * T), 1.0, 0.1);
  for (std::size_t i = 1; i < s.sxx.size(); ++i) {
    EXPECT_NEAR(s.sxy[i].real(), 2.0 * s.sxx[i], 1e-9 * s.sxx[i] + 1e-15);
  }
  const auto peaks = SpectrumPeaks(s.frequency_hz, s.sxx, 10.0, 5.0, 480.0);
  ASSERT_EQ(peaks.size(), 1u);
  EXPECT_NEAR(s.frequency_hz[peaks[0].first], 80.0, 1.0);
  const auto band = ExcitedBand(s.frequency_hz, s.sxx, 1e-3);
  EXPECT_GT(band.second, 450.0);  // white: the whole band is excited
  try {
    WelchSpectra(x, y, 1000, T);
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("power of 2"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace hapticrig::sysid
