#pragma once
/// @file
/// Open-loop excitation for identification, played through the Device
/// interface by the real-time loop (RealtimeLoop, one run per trial, every
/// tick logged) and recorded.
///
/// Commanded force per tick k (after reading x̂_k), by ExcitationLaw
/// (excitation/excitation_law.h):
///   F_k = sat( u_k + F_centre(x̂_k) ),   sat = clip to ±max_force,
/// where u_k is the excitation signal (chirp, multisine or PRBS, amplitude A,
/// tapered in and out) and F_centre a gentle centring policy that keeps the
/// device inside ±position_range_m of where the trial started (x_ref):
///   d = x̂_k - x_ref,
///   F_centre = -K_c d - K_w (|d| - 0.7 R)₊ sgn(d)   (K_w = 20 K_c, soft wall).
/// Both use only the measured position, and the *commanded* F_k the loop
/// wrote (force_command_N of its log, after the loop's interlocks) is what is
/// recorded and what the fit sees, so the centring is accounted for in the
/// fit exactly like the excitation. A trial that still leaves ±R is stopped:
/// the law commands zero from that tick, the loop stops and zeroes the force,
/// and RunExcitation throws an error naming the range.
///
/// Loop: rate 1/T of the device; clock "auto" is lockstep for simulated
/// devices (kind "sim": the plant advances one T per read, so the record is
/// exactly that of the sampled loop) and the device clock (a tick per fresh
/// report) for hid:// and usb://. The loop's safety interlocks stay on
/// (saturation at the device limit, velocity brake) except the instability
/// detector, which would read the tapered-in excitation as growth. Trial i
/// is logged to log_dir/trial_NN.hrlog (NN = i + 1, two digits or more) and
/// the rest after it to log_dir/rest_NN.hrlog; the record of each trial is
/// then read back from its log file (hapticrig.log/1). Without a log_dir the
/// record comes from the loop's in-memory copy of the same records.
///
/// Signals (t from the start of the trial, D = duration, taper w(t) a raised
/// cosine of length taper_s at both ends):
///   chirp:     u = A w(t) sin(φ(t)), instantaneous frequency f(t) sweeping
///              f_start -> f_stop, linearly or exponentially in time.
///   multisine: u = A w(t) Σ_j a sin(2π f_j t + φ_j), f_j = j/D on a log grid
///              of num_tones tones in [f_start, f_stop], Schroeder phases,
///              scaled so max |Σ| = 1.
///   PRBS:      u = ±A w(t), a maximum-length 15-bit LFSR sequence clocked at
///              f_stop (its power is flat up to about 0.4 f_stop).
/// High band (issue 14): a second exponential chirp sweeping
///   high_band_start_Hz -> high_band_stop_Hz (default 0.25/T: 250 Hz at 1 kHz)
/// with amplitude high_band_amplitude_N is added to u over the whole trial
/// (same taper; the sweep runs between the tapers, at the start frequency
/// during the first and the stop frequency during the last, so the top of
/// the band is played at full amplitude), so the record covers the band a structural mode or an
/// amplifier lag needs while the low-band signal keeps the device moving over
/// many encoder counts (which dithers the quantizer for the small
/// high-frequency motion). Where the device has a force limit, A plus the
/// high-band amplitude is kept within it (the high band is lowered and the
/// summary warns); high_band_amplitude_N = 0 turns it off.
/// Breakaway cycles (stiction, issue 14): after the signal, each trial ends
/// with breakaway_cycles cycles of breakaway_cycle_s (ExcitationLaw, see
/// excitation_law.h): a dwell of breakaway_dwell_s at rest (zero excitation;
/// friction stops the handle), then a slow ramp at breakaway_ramp_N_per_s in
/// alternating directions that ends as soon as the handle has moved
/// breakaway_motion_m (0: 5 encoder counts) from where the ramp began, or at
/// breakaway_peak_N (lowered to the force limit). A chirp rarely brings the
/// handle to rest, so without them a breakaway force above the sliding
/// friction is not in the record; with them the record holds the stick, the
/// breakaway at c_static and the slide after it. The recorded trial is then
/// duration_s + breakaway_cycles * breakaway_cycle_s long; breakaway_cycles = 0
/// turns them off. Each summary lists the ramp forces at which the handle
/// broke away and warns about cycles that reached the peak without moving.
/// A rest of rest_s separates the trials: zero force commanded through the
/// loop (the position range still watched), logged, not part of any record.
///
/// Optional force noise: force_noise_N > 0 adds white Gaussian noise of that
/// standard deviation to the force actually written, *not* to the record (nor
/// to the log: ActuatorNoiseDevice adds it below the loop): an actuator
/// disturbance the fit is not told about, for devices whose simulation has
/// no noise of its own.
#include <cstdint>
#include <string>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/sysid/fit.h"

namespace hapticrig {

enum class ExcitationKind : std::uint8_t { kChirp = 0, kMultisine = 1, kPrbs = 2 };
const char* ToString(ExcitationKind kind) noexcept;
/// "chirp", "multisine" or "prbs"; anything else throws std::invalid_argument.
ExcitationKind ExcitationKindFromString(const std::string& name);

struct ExcitationOptions {
  ExcitationKind kind = ExcitationKind::kChirp;
  double duration_s = 10.0;        ///< recorded length of each trial [s]
  double amplitude_N = 0.5;        ///< excitation amplitude A [N]
  double f_start_Hz = 2.0;         ///< band start [Hz]
  double f_stop_Hz = 20.0;         ///< band end [Hz] (PRBS clock)
  bool logarithmic_sweep = true;   ///< chirp: exponential (true) or linear sweep
  double taper_s = 0.5;            ///< raised-cosine taper at both ends [s]
  int num_tones = 24;              ///< multisine tones
  std::uint64_t seed = 1;          ///< PRBS start state / noise seed
  double rest_s = 1.0;             ///< rest between trials [s] (not recorded)
  double centring_stiffness_N_per_m = 2.0;  ///< K_c [N/m], 0 disables centring
  double position_range_m = 0.1;   ///< R: allowed |x̂ - x_ref| [m]
  double max_force_N = 0.0;        ///< clip [N]; 0: the device's limit (or none)
  double force_noise_N = 0.0;      ///< unrecorded actuator noise 1σ [N]
  double high_band_amplitude_N = 2.0;  ///< high-band chirp amplitude [N]; 0: none
  double high_band_start_Hz = 20.0;    ///< high-band sweep start [Hz]
  double high_band_stop_Hz = 0.0;      ///< high-band sweep end [Hz]; 0: 0.25 / T
  int breakaway_cycles = 4;              ///< dwell-and-ramp cycles after the signal; 0: none
  double breakaway_cycle_s = 0.8;        ///< length of each cycle [s]
  double breakaway_dwell_s = 0.25;       ///< rest before each ramp [s]
  double breakaway_ramp_N_per_s = 2.0;   ///< ramp rate [N/s]
  double breakaway_peak_N = 0.8;         ///< ramp ceiling [N] (lowered to the force limit)
  double breakaway_motion_m = 0.0;       ///< motion ending a ramp [m]; 0: 5 counts (or 0.25 mm)
  int trials = 1;                  ///< repeated trials
  /// Loop clock: "auto" (lockstep for kind "sim", else "device"), "host",
  /// "device" or "lockstep".
  std::string clock = "auto";
  /// The loop's watchdog: a trial stops if no fresh sample came for this
  /// long [s] (LoopOptions::watchdog_s).
  double watchdog_s = 0.1;
  /// Directory for the trial logs (created if missing); "": no files, the
  /// records come from the loop's in-memory copy.
  std::string log_dir;

  void Validate() const;
};

/// The excitation signal u_k for k = 0 .. round(duration/period) - 1 [N].
std::vector<double> ExcitationSignal(const ExcitationOptions& options, double period_s);

/// Summary of a run (Ceres style).
struct ExcitationSummary {
  bool usable = false;
  std::string message;
  std::vector<std::string> warnings;
  int trials_recorded = 0;
  double peak_force_N = 0.0;           ///< max |F| written
  double peak_excursion_m = 0.0;       ///< max |x̂ - x_ref|
  double saturated_fraction = 0.0;     ///< samples clipped at max_force
  /// Ramp force [N] at each breakaway seen, over all trials (breakaway cycles).
  std::vector<double> breakaway_forces_N;
  int breakaway_misses = 0;            ///< cycles whose ramp reached the peak unmoved
  std::string BriefReport() const;
};

struct ExcitationRun {
  std::vector<sysid::IdentificationRecord> records;  ///< one per trial
  ExcitationSummary summary;
  std::vector<std::string> log_paths;       ///< trial logs, one per trial ("" entries: none)
  std::vector<std::string> rest_log_paths;  ///< rest logs (trials - 1 of them when rest_s > 0)
  std::string clock;                        ///< the loop clock used
};

/// Plays options.trials trials through `device` with the real-time loop
/// (see the file comment) and records them. The device is configured and
/// activated if needed and deactivated at the end (also on error). Throws
/// std::runtime_error when the loop stops early (device error or
/// disconnection, watchdog, signal), the device leaves the position range,
/// or a log cannot be written or read back.
ExcitationRun RunExcitation(Device& device, const ExcitationOptions& options);

}  // namespace hapticrig
