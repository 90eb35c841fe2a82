#include "hapticrig/excitation/excitation.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "hapticrig/common/check.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/excitation/excitation_law.h"
#include "hapticrig/sysid/record_from_log.h"

namespace hapticrig {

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
  CheckPositive(watchdog_s, "excitation watchdog_s", "s");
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
  CheckNonNegative(high_band_amplitude_N, "excitation high_band_amplitude_N", "N");
  CheckPositive(high_band_start_Hz, "excitation high_band_start_Hz", "Hz");
  CheckNonNegative(high_band_stop_Hz, "excitation high_band_stop_Hz", "Hz");
  if (high_band_stop_Hz > 0.0 && !(high_band_stop_Hz > high_band_start_Hz)) {
    ThrowInvalid("excitation high band must have high_band_stop_Hz > high_band_start_Hz, got ",
                 high_band_start_Hz, " .. ", high_band_stop_Hz, " Hz (0 picks 0.25/T)");
  }
  if (breakaway_cycles < 0) {
    ThrowInvalid("excitation breakaway_cycles must be >= 0 (0: none), got ", breakaway_cycles);
  }
  if (breakaway_cycles > 0) {
    CheckPositive(breakaway_cycle_s, "excitation breakaway_cycle_s", "s");
    CheckNonNegative(breakaway_dwell_s, "excitation breakaway_dwell_s", "s");
    CheckPositive(breakaway_ramp_N_per_s, "excitation breakaway_ramp_N_per_s", "N/s");
    CheckPositive(breakaway_peak_N, "excitation breakaway_peak_N", "N");
    CheckNonNegative(breakaway_motion_m, "excitation breakaway_motion_m", "m");
    if (breakaway_dwell_s + breakaway_peak_N / breakaway_ramp_N_per_s >= breakaway_cycle_s) {
      ThrowInvalid("excitation breakaway_cycle_s = ", breakaway_cycle_s,
                   " s leaves no time after the dwell (", breakaway_dwell_s, " s) and the ramp to ",
                   breakaway_peak_N, " N at ", breakaway_ramp_N_per_s,
                   " N/s; lengthen the cycle, shorten the dwell or raise the ramp rate");
    }
  }
  if (trials < 1) ThrowInvalid("trials must be >= 1, got ", trials);
  if (clock != "auto" && clock != "host" && clock != "device" && clock != "lockstep") {
    ThrowInvalid("excitation clock must be \"auto\", \"host\", \"device\" or \"lockstep\", got \"",
                 clock, "\"");
  }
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
  for (double& v : u) v *= o.amplitude_N;
  if (o.high_band_amplitude_N > 0.0) {
    const double g0 = o.high_band_start_Hz;
    const double g1 = o.high_band_stop_Hz > 0.0 ? o.high_band_stop_Hz : 0.25 / period_s;
    if (g1 > 0.5 / period_s) {
      ThrowInvalid("excitation high_band_stop_Hz = ", g1, " Hz is above the Nyquist frequency ",
                   0.5 / period_s, " Hz of T = ", period_s, " s");
    }
    if (!(g1 > g0)) {
      ThrowInvalid("excitation high band ", g0, " .. ", g1, " Hz is empty at T = ", period_s,
                   " s; lower high_band_start_Hz or set high_band_amplitude_N = 0");
    }
    // The sweep runs between the tapers (at g0 during the first, g1 during the
    // last), so the top of the band is played at full amplitude.
    const double r = std::log(g1 / g0);
    const double ds = D - 2.0 * o.taper_s;
    for (int k = 0; k < n; ++k) {
      const double t = k * period_s;
      const double sw = std::clamp(t - o.taper_s, 0.0, ds);
      const double cycles = g0 * std::min(t, o.taper_s) + g0 * ds / r * (std::exp(r * sw / ds) - 1.0) +
                            g1 * std::max(0.0, t - o.taper_s - ds);
      u[k] += o.high_band_amplitude_N * std::sin(2.0 * kPi * cycles);
    }
  }
  // Raised-cosine taper in and out.
  for (int k = 0; k < n; ++k) {
    const double t = k * period_s;
    double w = 1.0;
    if (o.taper_s > 0.0) {
      if (t < o.taper_s) w = 0.5 * (1.0 - std::cos(kPi * t / o.taper_s));
      const double te = D - t;
      if (te < o.taper_s) w = std::min(w, 0.5 * (1.0 - std::cos(kPi * std::max(te, 0.0) / o.taper_s)));
    }
    u[k] *= w;
  }
  return u;
}

std::string ExcitationSummary::BriefReport() const {
  std::ostringstream os;
  os.precision(4);
  os << (usable ? "usable" : "UNUSABLE") << ", " << trials_recorded << " trial(s), peak force "
     << peak_force_N << " N, peak excursion " << peak_excursion_m * 1e3 << " mm, saturated "
     << 100.0 * saturated_fraction << " %";
  if (!breakaway_forces_N.empty()) {
    const auto [lo, hi] = std::minmax_element(breakaway_forces_N.begin(), breakaway_forces_N.end());
    os << ", " << breakaway_forces_N.size() << " breakaway(s) at " << *lo << ".." << *hi << " N";
  }
  if (!warnings.empty()) os << ", " << warnings.size() << " warning(s)";
  if (!usable) os << ": " << message;
  return os.str();
}

namespace {

std::string LogName(const char* stem, int index, int count) {
  const int width = std::max(2, static_cast<int>(std::to_string(count).size()));
  std::string num = std::to_string(index);
  if (static_cast<int>(num.size()) < width) num.insert(0, width - num.size(), '0');
  return std::string(stem) + "_" + num + ".hrlog";
}

nlohmann::json ExcitationJson(const ExcitationOptions& o, double limit_N) {
  return {{"kind", ToString(o.kind)},
          {"duration_s", o.duration_s},
          {"amplitude_N", o.amplitude_N},
          {"band_Hz", {o.f_start_Hz, o.f_stop_Hz}},
          {"high_band_amplitude_N", o.high_band_amplitude_N},
          {"high_band_Hz", {o.high_band_start_Hz, o.high_band_stop_Hz}},
          {"logarithmic_sweep", o.logarithmic_sweep},
          {"taper_s", o.taper_s},
          {"num_tones", o.num_tones},
          {"seed", o.seed},
          {"rest_s", o.rest_s},
          {"centring_stiffness_N_per_m", o.centring_stiffness_N_per_m},
          {"position_range_m", o.position_range_m},
          {"max_force_N", limit_N},
          {"force_noise_N", o.force_noise_N},
          {"force_noise_note", "added below the loop: not in force_law_N or force_command_N"},
          {"breakaway",
           {{"cycles", o.breakaway_cycles},
            {"cycle_s", o.breakaway_cycle_s},
            {"dwell_s", o.breakaway_dwell_s},
            {"ramp_N_per_s", o.breakaway_ramp_N_per_s},
            {"peak_N", o.breakaway_peak_N},
            {"motion_m", o.breakaway_motion_m}}},
          {"trials", o.trials}};
}

// Throws (after the caller's cleanup) when a loop run cannot give a record.
void CheckLoopRun(const ExcitationLoopRun& run, const ExcitationLaw& law, const char* what,
                  int trial, double range_m) {
  if (law.left_range()) {
    std::ostringstream os;
    os << "excitation: " << what << " " << trial << " left the position range ±" << range_m
       << " m at t = " << law.left_range_time_s() << " s (x - x_ref = " << law.left_range_offset_m()
       << " m); the force was set to zero and the run stopped; lower amplitude_N, raise "
          "f_start_Hz or centring_stiffness_N_per_m";
    throw std::runtime_error(os.str());
  }
  if (run.loop.reason != StopReason::kCompleted) {
    std::ostringstream os;
    os << "excitation: " << what << " " << trial << " stopped early (" << ToString(run.loop.reason)
       << ": " << run.loop.message << ") after " << run.loop.ticks << " of "
       << run.loop.deadlines_planned << " ticks; the force was set to zero";
    throw std::runtime_error(os.str());
  }
  if (!run.log_path.empty() && (run.log.ring_dropped > 0 || run.log.disk_lost_records > 0)) {
    std::ostringstream os;
    os << "excitation: the log " << run.log_path << " lost " << run.log.ring_dropped
       << " record(s) in the ring and " << run.log.disk_lost_records << " on disk ("
       << run.log.last_disk_error << "); free disk space or use another log_dir";
    throw std::runtime_error(os.str());
  }
  if (run.records.size() < run.loop.ticks) {
    std::ostringstream os;
    os << "excitation: the in-memory record of " << what << " " << trial << " kept "
       << run.records.size() << " of " << run.loop.ticks << " ticks";
    throw std::runtime_error(os.str());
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
  ExcitationOptions eo = o;  // the high band lowered to fit the force limit
  std::string high_band_note;
  if (limit > 0.0 && o.high_band_amplitude_N > 0.0 && o.amplitude_N + o.high_band_amplitude_N > limit) {
    eo.high_band_amplitude_N = std::max(0.0, limit - o.amplitude_N);
    std::ostringstream os;
    os << "high-band amplitude lowered from " << o.high_band_amplitude_N << " to "
       << eo.high_band_amplitude_N << " N to keep amplitude_N + high_band_amplitude_N within the "
       << "force limit " << limit << " N: a structural mode or lag is harder to see";
    high_band_note = os.str();
  }
  const std::vector<double> u = ExcitationSignal(eo, T);
  const int n_signal = static_cast<int>(u.size());
  const int cycle = o.breakaway_cycles > 0 ? static_cast<int>(std::lround(o.breakaway_cycle_s / T)) : 0;
  const int n = n_signal + o.breakaway_cycles * cycle;
  const int rest = static_cast<int>(std::lround(o.rest_s / T));
  const double delta = info.delta_m;

  LoopOptions lo;
  lo.rate_hz = 1.0 / T;
  const ClockSource automatic = info.kind == "sim" ? ClockSource::kLockstep : ClockSource::kDevice;
  lo.clock = o.clock == "auto" ? automatic : ParseClockSource(o.clock);
  lo.duration_s = n * T;
  lo.watchdog_s = o.watchdog_s;
  lo.enable_safety = true;
  lo.safety.max_force_N = limit;
  lo.safety.instability.enabled = false;  // the taper-in would read as growth
  lo.realtime.print_warnings = false;
  lo.Validate();  // e.g. a paced loop needs 250 .. 10000 Hz
  LoopOptions rest_lo = lo;
  rest_lo.duration_s = rest * T;

  ExcitationRun run;
  run.clock = ToString(lo.clock);
  ExcitationSummary& sum = run.summary;
  if (!high_band_note.empty()) sum.warnings.push_back(high_band_note);
  if (!o.log_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.log_dir, ec);
    if (ec || !std::filesystem::is_directory(o.log_dir)) {
      throw std::runtime_error("excitation: cannot create the log directory '" + o.log_dir +
                               "' (" + ec.message() + "); pass a writable log_dir");
    }
  }
  // The noise sits below the loop: the loop logs the clean command.
  std::unique_ptr<ActuatorNoiseDevice> noisy;
  if (o.force_noise_N > 0.0) {
    noisy = std::make_unique<ActuatorNoiseDevice>(device, o.force_noise_N, o.seed);
  }
  Device& excite = noisy ? static_cast<Device&>(*noisy) : device;

  ExcitationLawOptions lawo;
  lawo.period_s = T;
  lawo.centring_stiffness_N_per_m = o.centring_stiffness_N_per_m;
  lawo.position_range_m = o.position_range_m;
  lawo.max_force_N = limit;
  lawo.reference_from_first_sample = true;  // the first trial's first sample
  if (o.breakaway_cycles > 0) {
    lawo.breakaway_cycles = o.breakaway_cycles;
    lawo.breakaway_start = static_cast<std::size_t>(n_signal);
    lawo.breakaway_cycle_samples = static_cast<std::size_t>(cycle);
    lawo.breakaway_dwell_samples = static_cast<std::size_t>(std::lround(o.breakaway_dwell_s / T));
    lawo.breakaway_ramp_N_per_sample = o.breakaway_ramp_N_per_s * T;
    lawo.breakaway_peak_N = limit > 0.0 ? std::min(o.breakaway_peak_N, limit) : o.breakaway_peak_N;
    lawo.breakaway_motion_m =
        o.breakaway_motion_m > 0.0 ? o.breakaway_motion_m : (delta > 0.0 ? 5.0 * delta : 2.5e-4);
  }
  const nlohmann::json dev_json = ToJson(info);
  const nlohmann::json exc_json = ExcitationJson(eo, limit);
  std::size_t clipped = 0, total = 0;
  const auto path_for = [&](const char* stem, int index) {
    if (o.log_dir.empty()) return std::string();
    return (std::filesystem::path(o.log_dir) / LogName(stem, index, o.trials)).string();
  };
  try {
    if (device.state() == LifecycleState::kInactive) device.Activate();
    if (noisy) {
      noisy->Configure();
      noisy->Activate();
    }
    for (int trial = 0; trial < o.trials; ++trial) {
      std::ostringstream desc;
      desc << info.name << " (" << info.uri << "), " << ToString(o.kind) << " " << o.f_start_Hz
           << "-" << o.f_stop_Hz << " Hz, " << o.amplitude_N << " N, " << o.duration_s
           << " s";
      if (o.breakaway_cycles > 0) desc << " + " << o.breakaway_cycles << " breakaway cycles";
      desc << ", trial " << trial + 1 << "/" << o.trials;
      ExcitationLaw law(u, lawo);
      law.set_noise_device(noisy.get());
      nlohmann::json header = {
          {"device", dev_json},
          {"law",
           {{"name", "excitation"},
            {"equation",
             "F_k = sat(u_k - K_c d - 20 K_c (|d| - 0.7 R)+ sgn(d)), d = x_hat - x_ref"},
            {"reference_position_m", lawo.reference_from_first_sample
                                         ? nlohmann::json("first sample")
                                         : nlohmann::json(lawo.reference_position_m)}}},
          {"excitation", exc_json},
          {"trial", trial + 1},
          {"description", desc.str()},
          {"loop", {{"rate_hz", lo.rate_hz}, {"duration_s", lo.duration_s},
                    {"clock", ToString(lo.clock)}, {"instability_detector", false}}}};
      const std::string path = path_for("trial", trial + 1);
      ExcitationLoopRun lr = RunExcitationLoop(excite, law, lo, path, header);
      sum.peak_excursion_m = std::max(sum.peak_excursion_m, law.peak_excursion_m());
      for (double f : law.breakaway_forces_N()) sum.breakaway_forces_N.push_back(f);
      sum.breakaway_misses += law.breakaway_misses();
      CheckLoopRun(lr, law, "trial", trial + 1, o.position_range_m);
      // All trials are centred on where the first one started.
      lawo.reference_from_first_sample = false;
      lawo.reference_position_m = law.reference_position_m();
      // The fit's record: read back from the log file, or the loop's
      // in-memory copy of the same records when there is no file.
      sysid::IdentificationRecord rec =
          path.empty() ? sysid::LogRecordsToIdentificationRecord(lr.records, T, delta, limit, desc.str())
                       : sysid::IdentificationRecordFromLog(path);
      if (static_cast<int>(rec.time_s.size()) != n) {
        sum.warnings.push_back("trial " + std::to_string(trial + 1) + " has " +
                               std::to_string(rec.time_s.size()) + " fresh samples of " +
                               std::to_string(n) + " (skipped reports or read timeouts)");
      }
      for (double f : rec.force_N) sum.peak_force_N = std::max(sum.peak_force_N, std::abs(f));
      clipped += law.clipped_samples();
      if (lr.loop.brake_ticks > 0) {
        sum.warnings.push_back("trial " + std::to_string(trial + 1) + ": the loop's velocity brake "
                               "acted in " + std::to_string(lr.loop.brake_ticks) +
                               " ticks (its force is in the record); lower amplitude_N");
      }
      total += rec.force_N.size();
      run.records.push_back(std::move(rec));
      run.log_paths.push_back(path);
      ++sum.trials_recorded;
      // Rest: zero force through the loop (range still watched), logged, not recorded.
      if (trial + 1 < o.trials && rest > 0) {
        ExcitationLawOptions resto = lawo;
        resto.centring_stiffness_N_per_m = 0.0;
        ExcitationLaw zero({}, resto);
        nlohmann::json rest_header = header;
        rest_header["law"] = {{"name", "rest"}, {"equation", "F_k = 0"},
                              {"reference_position_m", resto.reference_position_m}};
        rest_header["loop"]["duration_s"] = rest_lo.duration_s;
        const std::string rest_path = path_for("rest", trial + 1);
        const ExcitationLoopRun rr =
            RunExcitationLoop(device, zero, rest_lo, rest_path, rest_header);
        CheckLoopRun(rr, zero, "the rest after trial", trial + 1, o.position_range_m);
        run.rest_log_paths.push_back(rest_path);
      }
    }
  } catch (...) {
    device.SafeStop();
    if (device.state() == LifecycleState::kActive) device.Deactivate();
    throw;
  }
  if (device.state() == LifecycleState::kActive) device.Deactivate();
  sum.saturated_fraction = total > 0 ? static_cast<double>(clipped) / total : 0.0;
  sum.usable = true;
  sum.message = "ok";
  if (sum.saturated_fraction > 0.05) {
    sum.warnings.push_back("the force was clipped at the limit in more than 5 % of the samples");
  }
  if (sum.breakaway_misses > 0) {
    std::ostringstream os;
    os << sum.breakaway_misses << " breakaway ramp(s) reached " << lawo.breakaway_peak_N
       << " N without moving the handle " << lawo.breakaway_motion_m * 1e3
       << " mm: stiction above that level is not in the record; raise breakaway_peak_N";
    sum.warnings.push_back(os.str());
  }
  if (sum.peak_excursion_m > 0.7 * o.position_range_m) {
    sum.warnings.push_back("the device reached the soft wall (70 % of position_range_m)");
  }
  return run;
}

}  // namespace hapticrig
