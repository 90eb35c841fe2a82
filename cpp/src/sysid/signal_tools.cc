#include "hapticrig/sysid/signal_tools.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "hapticrig/common/check.h"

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

void Fft(std::vector<std::complex<double>>& a) {
  const std::size_t n = a.size();
  for (std::size_t i = 1, j = 0; i < n; ++i) {
    std::size_t bit = n >> 1;
    for (; j & bit; bit >>= 1) j ^= bit;
    j ^= bit;
    if (i < j) std::swap(a[i], a[j]);
  }
  for (std::size_t len = 2; len <= n; len <<= 1) {
    const double ang = -2.0 * M_PI / static_cast<double>(len);
    const std::complex<double> wl(std::cos(ang), std::sin(ang));
    for (std::size_t i = 0; i < n; i += len) {
      std::complex<double> w(1.0, 0.0);
      for (std::size_t k = 0; k < len / 2; ++k) {
        const std::complex<double> u = a[i + k], v = a[i + k + len / 2] * w;
        a[i + k] = u + v;
        a[i + k + len / 2] = u - v;
        w *= wl;
      }
    }
  }
}

CrossSpectra WelchSpectra(const std::vector<double>& x, const std::vector<double>& y, int nfft,
                          double period_s) {
  if (nfft < 8 || (nfft & (nfft - 1)) != 0) {
    ThrowInvalid("spectrum window nfft must be a power of 2 >= 8, got ", nfft);
  }
  if (x.size() != y.size() || static_cast<int>(x.size()) < nfft) {
    ThrowInvalid("spectrum needs two signals of equal length >= nfft = ", nfft, ", got ", x.size(),
                 " and ", y.size(), " samples; shorten spectrum_nfft or record longer");
  }
  const int half = nfft / 2;
  CrossSpectra s;
  s.frequency_hz.resize(half + 1);
  for (int i = 0; i <= half; ++i) s.frequency_hz[i] = i / (nfft * period_s);
  s.sxx.assign(half + 1, 0.0);
  s.syy.assign(half + 1, 0.0);
  s.sxy.assign(half + 1, {0.0, 0.0});
  std::vector<double> win(nfft);
  double wss = 0.0;
  for (int k = 0; k < nfft; ++k) {
    win[k] = 0.5 - 0.5 * std::cos(2.0 * M_PI * k / nfft);
    wss += win[k] * win[k];
  }
  std::vector<std::complex<double>> fx(nfft), fy(nfft);
  const int n = static_cast<int>(x.size());
  for (int start = 0; start + nfft <= n; start += half) {
    double mx = 0.0, my = 0.0;
    for (int k = 0; k < nfft; ++k) {
      mx += x[start + k];
      my += y[start + k];
    }
    mx /= nfft;
    my /= nfft;
    for (int k = 0; k < nfft; ++k) {
      fx[k] = {(x[start + k] - mx) * win[k], 0.0};
      fy[k] = {(y[start + k] - my) * win[k], 0.0};
    }
    Fft(fx);
    Fft(fy);
    for (int i = 0; i <= half; ++i) {
      s.sxx[i] += std::norm(fx[i]);
      s.syy[i] += std::norm(fy[i]);
      s.sxy[i] += std::conj(fx[i]) * fy[i];
    }
    ++s.windows;
  }
  const double scale = period_s / (wss * s.windows);
  for (int i = 0; i <= half; ++i) {
    const double one_sided = (i == 0 || i == half) ? 1.0 : 2.0;
    s.sxx[i] *= scale * one_sided;
    s.syy[i] *= scale * one_sided;
    s.sxy[i] *= scale * one_sided;
  }
  return s;
}

std::vector<std::pair<int, double>> SpectrumPeaks(const std::vector<double>& frequency_hz,
                                                  const std::vector<double>& psd, double factor,
                                                  double f_min, double f_max, int max_peaks) {
  std::vector<std::pair<int, double>> peaks;
  const int n = static_cast<int>(psd.size());
  const double q = 2.0;  // the floor: the median over ±1 octave
  for (int i = 1; i + 1 < n; ++i) {
    const double f = frequency_hz[i];
    if (f < f_min || f > f_max) continue;
    bool local_max = true;  // the largest within ±3 bins
    for (int j = std::max(1, i - 3); j <= std::min(n - 1, i + 3); ++j) local_max = local_max && psd[i] >= psd[j];
    if (!local_max) continue;
    std::vector<double> around;
    for (int j = 1; j < n; ++j) {
      if (frequency_hz[j] >= f / q && frequency_hz[j] <= f * q) around.push_back(psd[j]);
    }
    if (around.size() < 5) continue;  // too few bins to call a median a floor
    const double floor = Median(around);
    if (floor > 0.0 && psd[i] >= factor * floor) peaks.emplace_back(i, psd[i] / floor);
  }
  std::sort(peaks.begin(), peaks.end(),
            [](const auto& a, const auto& b) { return a.second > b.second; });
  if (static_cast<int>(peaks.size()) > max_peaks) peaks.resize(max_peaks);
  return peaks;
}

std::pair<double, double> ExcitedBand(const std::vector<double>& frequency_hz,
                                      const std::vector<double>& psd, double rel) {
  double peak = 0.0;
  for (std::size_t i = 1; i < psd.size(); ++i) peak = std::max(peak, psd[i]);
  double lo = 0.0, hi = 0.0;
  bool found = false;
  for (std::size_t i = 1; i < psd.size(); ++i) {
    if (psd[i] >= rel * peak && peak > 0.0) {
      if (!found) lo = frequency_hz[i];
      hi = frequency_hz[i];
      found = true;
    }
  }
  return {lo, hi};
}

}  // namespace hapticrig::sysid
