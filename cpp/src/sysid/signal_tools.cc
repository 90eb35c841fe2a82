#include "hapticrig/sysid/signal_tools.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hapticrig::sysid {

std::vector<double> MedianFilter(const std::vector<double>& x, int half_width) {
  const int n = static_cast<int>(x.size());
  std::vector<double> out(x.size());
  std::vector<double> window;
  window.reserve(2 * half_width + 1);
  for (int k = 0; k < n; ++k) {
    const int lo = std::max(0, k - half_width), hi = std::min(n - 1, k + half_width);
    window.assign(x.begin() + lo, x.begin() + hi + 1);
    auto mid = window.begin() + window.size() / 2;
    std::nth_element(window.begin(), mid, window.end());
    out[k] = *mid;
  }
  return out;
}

std::vector<double> GaussianSmooth(const std::vector<double>& x, double sigma_samples) {
  const int n = static_cast<int>(x.size());
  if (!(sigma_samples > 0.0)) return x;
  const int half = static_cast<int>(std::ceil(4.0 * sigma_samples));
  std::vector<double> kernel(2 * half + 1);
  for (int j = -half; j <= half; ++j) {
    kernel[j + half] = std::exp(-0.5 * (j / sigma_samples) * (j / sigma_samples));
  }
  std::vector<double> out(x.size());
  for (int k = 0; k < n; ++k) {
    const int lo = std::max(-half, -k), hi = std::min(half, n - 1 - k);
    // Symmetric truncation at the ends keeps the smoother unbiased on a ramp.
    const int w = std::min(-lo, hi);
    double s = 0.0, ws = 0.0;
    for (int j = -w; j <= w; ++j) {
      s += kernel[j + half] * x[k + j];
      ws += kernel[j + half];
    }
    out[k] = s / ws;
  }
  return out;
}

double Median(std::vector<double> x) {
  if (x.empty()) return std::numeric_limits<double>::quiet_NaN();
  auto mid = x.begin() + x.size() / 2;
  std::nth_element(x.begin(), mid, x.end());
  return *mid;
}

std::vector<double> SegmentAutocorrelation(const std::vector<double>& r, int block_length,
                                           int max_lag) {
  std::vector<double> rho(std::max(max_lag, 0), 0.0);
  const int n = static_cast<int>(r.size());
  double r0 = 0.0;
  for (double v : r) r0 += v * v;
  if (r0 <= 0.0 || block_length < 2) return rho;
  for (int lag = 1; lag <= max_lag; ++lag) {
    double s = 0.0;
    for (int b0 = 0; b0 < n; b0 += block_length) {
      const int b1 = std::min(n, b0 + block_length);
      for (int k = b0; k + lag < b1; ++k) s += r[k] * r[k + lag];
    }
    rho[lag - 1] = s / r0;
  }
  return rho;
}

}  // namespace hapticrig::sysid
