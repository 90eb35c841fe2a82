#pragma once
/// @file
/// Small signal utilities used by the identification (not real-time code).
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

}  // namespace hapticrig::sysid
