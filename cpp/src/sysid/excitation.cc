#include "hapticrig/sysid/excitation.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <stdexcept>

#include "hapticrig/common/check.h"

namespace hapticrig::sysid {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

const char* ToString(ExcitationKind kind) noexcept {
  switch (kind) {
    case ExcitationKind::kChirp: return "chirp";
    case ExcitationKind::kMultisine: return "multisine";
    case ExcitationKind::kPrbs: return "prbs";
  }
  return "unknown";
}

ExcitationKind ExcitationKindFromString(const std::string& name) {
  if (name == "chirp") return ExcitationKind::kChirp;
  if (name == "multisine") return ExcitationKind::kMultisine;
  if (name == "prbs") return ExcitationKind::kPrbs;
  ThrowInvalid("excitation must be \"chirp\", \"multisine\" or \"prbs\", got \"", name, "\"");
}

void ExcitationOptions::Validate() const {
  CheckPositive(duration_s, "excitation duration_s", "s");
  CheckPositive(amplitude_N, "excitation amplitude_N", "N");
  CheckPositive(f_start_Hz, "excitation f_start_Hz", "Hz");
  CheckPositive(f_stop_Hz, "excitation f_stop_Hz", "Hz");
  if (!(f_stop_Hz > f_start_Hz)) {
    ThrowInvalid("excitation band must have f_stop_Hz > f_start_Hz, got ", f_start_Hz, " .. ",
                 f_stop_Hz, " Hz");
  }
  CheckNonNegative(taper_s, "excitation taper_s", "s");
  if (2.0 * taper_s >= duration_s) {
    ThrowInvalid("excitation taper_s = ", taper_s, " s leaves nothing of duration_s = ", duration_s,
                 " s; use taper_s < duration_s / 2");
  }
  if (num_tones < 1) ThrowInvalid("multisine num_tones must be >= 1, got ", num_tones);
  CheckNonNegative(rest_s, "rest_s", "s");
  CheckNonNegative(centring_stiffness_N_per_m, "centring_stiffness_N_per_m", "N/m");
  CheckPositive(position_range_m, "position_range_m", "m");
  CheckNonNegative(max_force_N, "excitation max_force_N", "N");
  CheckNonNegative(force_noise_N, "force_noise_N", "N");
  if (trials < 1) ThrowInvalid("trials must be >= 1, got ", trials);
}

std::vector<double> ExcitationSignal(const ExcitationOptions& o, double period_s) {
  o.Validate();
  CheckPositive(period_s, "sample period", "s");
  const int n = static_cast<int>(std::lround(o.duration_s / period_s));
  const double D = o.duration_s;
  if (o.f_stop_Hz > 0.5 / period_s) {
    ThrowInvalid("excitation f_stop_Hz = ", o.f_stop_Hz, " Hz is above the Nyquist frequency ",
                 0.5 / period_s, " Hz of T = ", period_s, " s");
  }
  std::vector<double> u(n, 0.0);
  switch (o.kind) {
    case ExcitationKind::kChirp: {
      const double f0 = o.f_start_Hz, f1 = o.f_stop_Hz;
      const double r = std::log(f1 / f0);
      for (int k = 0; k < n; ++k) {
        const double t = k * period_s;
        const double phase = o.logarithmic_sweep
                                 ? 2.0 * kPi * f0 * D / r * (std::exp(r * t / D) - 1.0)
                                 : 2.0 * kPi * (f0 * t + 0.5 * (f1 - f0) * t * t / D);
        u[k] = std::sin(phase);
      }
      break;
    }
    case ExcitationKind::kMultisine: {
      // Tones on the record's frequency grid j/D, log spaced, unique.
      std::vector<int> harmonics;
      const double j0 = std::max(1.0, o.f_start_Hz * D), j1 = o.f_stop_Hz * D;
      for (int i = 0; i < o.num_tones; ++i) {
        const double frac = o.num_tones == 1 ? 0.0 : static_cast<double>(i) / (o.num_tones - 1);
        const int j = static_cast<int>(std::lround(j0 * std::pow(j1 / j0, frac)));
        if (harmonics.empty() || j > harmonics.back()) harmonics.push_back(j);
      }
      const int J = static_cast<int>(harmonics.size());
      double peak = 0.0;
      for (int k = 0; k < n; ++k) {
        const double t = k * period_s;
        double s = 0.0;
        for (int i = 0; i < J; ++i) {
          const double phi = -kPi * i * (i + 1) / J;  // Schroeder: low crest factor
          s += std::sin(2.0 * kPi * harmonics[i] / D * t + phi);
        }
        u[k] = s;
        peak = std::max(peak, std::abs(s));
      }
      for (double& v : u) v /= peak;
      break;
    }
    case ExcitationKind::kPrbs: {
      const int bit = std::max(1, static_cast<int>(std::lround(1.0 / (o.f_stop_Hz * period_s))));
      std::uint32_t lfsr = static_cast<std::uint32_t>(o.seed % 32767u) + 1u;  // never 0
      double level = 1.0;
      for (int k = 0; k < n; ++k) {
        if (k % bit == 0) {
          const std::uint32_t fb = ((lfsr >> 14) ^ (lfsr >> 13)) & 1u;  // x^15 + x^14 + 1
          lfsr = ((lfsr << 1) | fb) & 0x7fffu;
          level = (lfsr & 1u) ? 1.0 : -1.0;
        }
        u[k] = level;
      }
      break;
    }
  }
  // Raised-cosine taper in and out, then amplitude.
  for (int k = 0; k < n; ++k) {
    const double t = k * period_s;
    double w = 1.0;
    if (o.taper_s > 0.0) {
      if (t < o.taper_s) w = 0.5 * (1.0 - std::cos(kPi * t / o.taper_s));
      const double te = D - t;
      if (te < o.taper_s) w = std::min(w, 0.5 * (1.0 - std::cos(kPi * std::max(te, 0.0) / o.taper_s)));
    }
    u[k] *= o.amplitude_N * w;
  }
  return u;
}

std::string ExcitationSummary::BriefReport() const {
  std::ostringstream os;
  os.precision(4);
  os << (usable ? "usable" : "UNUSABLE") << ", " << trials_recorded << " trial(s), peak force "
     << peak_force_N << " N, peak excursion " << peak_excursion_m * 1e3 << " mm, saturated "
     << 100.0 * saturated_fraction << " %";
  if (!warnings.empty()) os << ", " << warnings.size() << " warning(s)";
  if (!usable) os << ": " << message;
  return os.str();
}

namespace {

// Reads one fresh sample, retrying timeouts; throws on any other status.
DeviceSample ReadFresh(Device& device) {
  DeviceSample s;
  for (int attempt = 0; attempt < 1000; ++attempt) {
    const IoStatus st = device.Read(&s);
    if (st == IoStatus::kOk) return s;
    if (st != IoStatus::kTimeout) {
      throw std::runtime_error(std::string("excitation: device read failed: ") + ToString(st));
    }
  }
  throw std::runtime_error("excitation: device read timed out 1000 times in a row");
}

void WriteOrThrow(Device& device, double force_N) {
  const IoStatus st = device.Write(force_N);
  if (st != IoStatus::kOk) {
    throw std::runtime_error(std::string("excitation: device write failed: ") + ToString(st));
  }
}

}  // namespace

ExcitationRun RunExcitation(Device& device, const ExcitationOptions& o) {
  o.Validate();
  if (device.state() == LifecycleState::kUnconfigured) device.Configure();
  const DeviceInfo info = device.Info();
  if (!(info.period_s > 0.0)) {
    ThrowInvalid("device ", info.uri, " reports period_s = ", info.period_s,
                 "; the excitation needs the sample period");
  }
  const double T = info.period_s;
  double limit = o.max_force_N;
  if (info.max_force_N > 0.0) limit = limit > 0.0 ? std::min(limit, info.max_force_N) : info.max_force_N;
  if (limit > 0.0 && o.amplitude_N > limit) {
    ThrowInvalid("excitation amplitude_N = ", o.amplitude_N, " N exceeds the force limit ", limit,
                 " N; lower the amplitude");
  }
  const std::vector<double> u = ExcitationSignal(o, T);
  const int n = static_cast<int>(u.size());
  const int rest = static_cast<int>(std::lround(o.rest_s / T));
  const double delta = info.counts_per_m > 0.0 ? 1.0 / info.counts_per_m : 0.0;
  std::mt19937_64 rng(o.seed ^ 0x9e3779b97f4a7c15ull);
  std::normal_distribution<double> noise(0.0, 1.0);

  ExcitationRun run;
  ExcitationSummary& sum = run.summary;
  if (device.state() == LifecycleState::kInactive) device.Activate();
  std::size_t saturated = 0, total = 0;
  double x_ref = 0.0;  // where the first trial started; all trials are centred on it
  try {
    for (int trial = 0; trial < o.trials; ++trial) {
      IdentificationRecord rec;
      rec.delta_m = delta;
      rec.period_s = T;
      rec.max_force_N = limit;
      std::ostringstream desc;
      desc << info.name << " (" << info.uri << "), " << ToString(o.kind) << " " << o.f_start_Hz
           << "-" << o.f_stop_Hz << " Hz, " << o.amplitude_N << " N, " << o.duration_s
           << " s, trial " << trial + 1 << "/" << o.trials;
      rec.description = desc.str();
      rec.time_s.reserve(n);
      rec.position_m.reserve(n);
      rec.force_N.reserve(n);
      auto centring = [&](double x) {
        const double d = x - x_ref;
        const double kc = o.centring_stiffness_N_per_m;
        const double wall = std::max(std::abs(d) - 0.7 * o.position_range_m, 0.0);
        return -kc * d - 20.0 * kc * wall * (d > 0.0 ? 1.0 : -1.0);
      };
      auto clip = [&](double f) { return limit > 0.0 ? std::clamp(f, -limit, limit) : f; };
      for (int k = 0; k < n; ++k) {
        const DeviceSample s = ReadFresh(device);
        if (trial == 0 && k == 0) x_ref = s.position_m;
        const double d = s.position_m - x_ref;
        sum.peak_excursion_m = std::max(sum.peak_excursion_m, std::abs(d));
        if (std::abs(d) > o.position_range_m) {
          device.SafeStop();
          std::ostringstream os;
          os << "excitation: trial " << trial + 1 << " left the position range ±"
             << o.position_range_m << " m at t = " << k * T << " s (x - x_ref = " << d
             << " m); lower amplitude_N, raise f_start_Hz or centring_stiffness_N_per_m";
          throw std::runtime_error(os.str());
        }
        const double raw = u[k] + centring(s.position_m);
        const double f = clip(raw);
        if (f != raw) ++saturated;
        ++total;
        const double applied = o.force_noise_N > 0.0 ? f + o.force_noise_N * noise(rng) : f;
        WriteOrThrow(device, applied);
        rec.time_s.push_back(k * T);
        rec.position_m.push_back(s.position_m);
        rec.force_N.push_back(f);
        sum.peak_force_N = std::max(sum.peak_force_N, std::abs(f));
      }
      run.records.push_back(std::move(rec));
      ++sum.trials_recorded;
      // Rest: zero excitation, centring on, not recorded.
      if (trial + 1 < o.trials) {
        for (int k = 0; k < rest; ++k) {
          const DeviceSample s = ReadFresh(device);
          WriteOrThrow(device, clip(centring(s.position_m)));
        }
      }
    }
  } catch (...) {
    device.SafeStop();
    if (device.state() == LifecycleState::kActive) device.Deactivate();
    throw;
  }
  if (device.state() == LifecycleState::kActive) device.Deactivate();
  sum.saturated_fraction = total > 0 ? static_cast<double>(saturated) / total : 0.0;
  sum.usable = true;
  sum.message = "ok";
  if (sum.saturated_fraction > 0.05) {
    sum.warnings.push_back("the force was clipped at the limit in more than 5 % of the samples");
  }
  if (sum.peak_excursion_m > 0.7 * o.position_range_m) {
    sum.warnings.push_back("the device reached the soft wall (70 % of position_range_m)");
  }
  return run;
}

}  // namespace hapticrig::sysid
