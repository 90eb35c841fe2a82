#pragma once
/// @file
/// Small signal utilities used by the identification (not real-time code).
#include <complex>
#include <vector>

namespace hapticrig::sysid {

/// Running median over 2·half_width + 1 samples (window shrinks at the ends).
/// Removes isolated encoder glitches before differentiation.
std::vector<double> MedianFilter(const std::vector<double>& x, int half_width);

/// Zero-phase Gaussian smoothing with standard deviation sigma_samples,
/// kernel truncated at ±4σ and renormalised at the ends (so a constant stays
/// constant and a ramp stays a ramp away from the ends).
std::vector<double> GaussianSmooth(const std::vector<double>& x, double sigma_samples);

/// Median of the values (copy); NaN for an empty vector.
double Median(std::vector<double> x);

/// Normalised autocorrelation ρ(ℓ) = Σ r_k r_{k+ℓ} / Σ r_k², ℓ = 1..max_lag,
/// with products taken only within consecutive blocks of block_length samples
/// (the shooting segments: the residual is not continuous across them).
std::vector<double> SegmentAutocorrelation(const std::vector<double>& r, int block_length,
                                           int max_lag);

/// Welch estimates of the auto- and cross-spectra of x and y (equal
/// lengths) over Hann windows of nfft samples (a power of 2) with 50 %
/// overlap, one-sided, scaled to density [unit²/Hz] for sample period T.
/// Bin i is at frequency i / (nfft T), i = 0 .. nfft/2.
struct CrossSpectra {
  std::vector<double> frequency_hz;
  std::vector<double> sxx, syy;
  std::vector<std::complex<double>> sxy;  ///< E[X* Y]
  int windows = 0;
};
/// Throws std::invalid_argument when nfft is not a power of 2 >= 8 or the
/// signals are shorter than nfft.
CrossSpectra WelchSpectra(const std::vector<double>& x, const std::vector<double>& y, int nfft,
                          double period_s);

/// In-place radix-2 FFT (size a power of 2).
void Fft(std::vector<std::complex<double>>& a);

/// Peaks of a spectrum: maxima over ±3 bins at least `factor` above the
/// median of the spectrum over ±1 octave, between f_min and f_max [Hz]; returned as
/// (index, ratio) pairs, strongest first, at most max_peaks.
std::vector<std::pair<int, double>> SpectrumPeaks(const std::vector<double>& frequency_hz,
                                                  const std::vector<double>& psd, double factor,
                                                  double f_min, double f_max, int max_peaks = 5);

/// The band [lo, hi] [Hz] where psd >= rel · max(psd) over f > 0 (first and
/// last such bins).
std::pair<double, double> ExcitedBand(const std::vector<double>& frequency_hz,
                                      const std::vector<double>& psd, double rel = 1e-3);

}  // namespace hapticrig::sysid
