#pragma once
/// @file
/// The identification excitation as a ControlLaw run by the real-time loop.
///
/// ExcitationLaw (open loop plus a gentle centring term). Per Update k, with
/// the measured position x̂_k and the reference x_ref (the first sample of the
/// first trial, or given):
///   d   = x̂_k - x_ref
///   F_k = sat( u_k + F_centre(d) ),   sat = clip to ±max_force_N (0: none),
///   F_centre(d) = -K_c d - K_w (|d| - 0.7 R)₊ sgn(d),   K_w = 20 K_c,
/// where u_k is the precomputed excitation signal (u_k = 0 past its end) and
/// R = position_range_m. If |d| > R the law returns 0 from that tick on,
/// remembers when and where, and asks the loop to stop (RealtimeLoop::
/// RequestStop, which takes effect at the next tick; the loop then commands
/// zero force).
///
/// Breakaway cycles (stiction, issue 14), when breakaway_cycles > 0: from
/// sample breakaway_start on, cycle j = 0, 1, ... of breakaway_cycle_samples
/// samples replaces u_k by a dwell at rest (u = 0 for breakaway_dwell_samples)
/// followed by a slow ramp u = s_j r (k - k_ramp), s_j = +1, -1, +1, ...
/// (alternating, so the handle comes back), r = breakaway_ramp_N_per_sample,
/// that ends (u = 0 for the rest of the cycle) at the first sample whose
/// |x̂ - x̂_ramp start| >= breakaway_motion_m (the handle broke away) or when
/// |u| would pass breakaway_peak_N (no breakaway up to the peak). The ramp
/// force at the end is remembered (breakaway_forces_N). This is feedback on
/// the measured position only; the force commanded is what the loop logs.
/// The loop logs F_k as force_law_N and what it wrote after its
/// safety interlocks as force_command_N: the latter is what the fit uses, so
/// the centring (and any interlock action) is accounted for exactly.
///
/// ActuatorNoiseDevice: a Device wrapper that adds white Gaussian noise of
/// σ = force_noise_N to each force the law asks it to (ArmNextWrite, called
/// by ExcitationLaw::Update) *after* the loop has logged the command: an
/// actuator disturbance the fit is not told about. Safety-stop writes (zero
/// force at the end of a run, on errors) are passed through unchanged.
///
/// The way back from a trial's log to the fit's IdentificationRecord is
/// sysid/record_from_log.h.
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "hapticrig/control/control_law.h"
#include "hapticrig/device/device.h"
#include "hapticrig/logging/log_record.h"
#include "hapticrig/logging/log_writer.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/sysid/fit.h"

namespace hapticrig {

class ActuatorNoiseDevice;

struct ExcitationLawOptions {
  double period_s = 0.001;                  ///< sample period T [s] (for t in messages)
  double centring_stiffness_N_per_m = 2.0;  ///< K_c [N/m]; 0: no centring (and no soft wall)
  double position_range_m = 0.1;            ///< R: allowed |x̂ - x_ref| [m]
  double max_force_N = 0.0;                 ///< clip [N]; 0: none
  bool reference_from_first_sample = true;  ///< x_ref = the first x̂ (else reference_position_m)
  double reference_position_m = 0.0;        ///< x_ref [m] when not from the first sample
  int breakaway_cycles = 0;                  ///< dwell-and-ramp cycles; 0: none
  std::size_t breakaway_start = 0;           ///< first sample of the cycles (after u)
  std::size_t breakaway_cycle_samples = 0;   ///< samples per cycle
  std::size_t breakaway_dwell_samples = 0;   ///< rest before each ramp [samples]
  double breakaway_ramp_N_per_sample = 0.0;  ///< ramp rate r [N/sample]
  double breakaway_peak_N = 0.0;             ///< ramp ceiling [N]
  double breakaway_motion_m = 0.0;           ///< motion that ends a ramp [m]
  /// Throws std::invalid_argument naming the bad field.
  void Validate() const;
};

class ExcitationLaw final : public ControlLaw {
 public:
  /// `signal_N` (u_k [N]) is copied; an empty signal gives the centring alone.
  ExcitationLaw(std::vector<double> signal_N, const ExcitationLawOptions& options);

  double Update(double x_hat_m) noexcept override;
  /// Back to sample 0; the reference is taken again if from the first sample.
  void Reset() noexcept override;

  /// The loop to stop when the range is left (null: none). Must outlive Run.
  void set_stop_target(RealtimeLoop* loop) noexcept { loop_ = loop; }
  /// The wrapper to arm for noise on each excitation write (null: none).
  void set_noise_device(ActuatorNoiseDevice* noise) noexcept { noise_ = noise; }

  std::size_t samples() const noexcept { return k_; }       ///< Updates so far
  bool left_range() const noexcept { return left_range_; }
  double left_range_time_s() const noexcept { return left_time_s_; }   ///< t of the violation
  double left_range_offset_m() const noexcept { return left_offset_m_; }///< d at the violation
  bool has_reference() const noexcept { return have_ref_; }
  double reference_position_m() const noexcept { return x_ref_; }
  double peak_excursion_m() const noexcept { return peak_excursion_m_; }  ///< max |d|
  std::size_t clipped_samples() const noexcept { return clipped_; }      ///< sat was active
  const ExcitationLawOptions& options() const noexcept { return options_; }
  /// |ramp force| [N] at the end of each breakaway cycle that broke away (in order).
  const std::vector<double>& breakaway_forces_N() const noexcept { return breakaway_forces_; }
  /// Breakaway cycles whose ramp reached the peak without motion.
  int breakaway_misses() const noexcept { return breakaway_misses_; }

 private:
  std::vector<double> u_;
  ExcitationLawOptions options_;
  RealtimeLoop* loop_ = nullptr;
  ActuatorNoiseDevice* noise_ = nullptr;
  std::size_t k_ = 0;
  bool have_ref_ = false;
  double x_ref_ = 0.0;
  bool left_range_ = false;
  double left_time_s_ = 0.0, left_offset_m_ = 0.0;
  double peak_excursion_m_ = 0.0;
  std::size_t clipped_ = 0;
  // Breakaway cycle state.
  double ramp_start_x_ = 0.0;
  bool ramp_done_ = false;
  std::vector<double> breakaway_forces_;
  int breakaway_misses_ = 0;
  double BreakawayForce(std::size_t k, double x_hat_m) noexcept;
};

/// Forwards everything to `inner` (not owned, must outlive it); adds
/// N(0, σ²) to the next write after ArmNextWrite(). Its lifecycle drives the
/// inner device's (Configure/Activate/Deactivate only where the inner device
/// is not there yet); Shutdown() zeroes the force but leaves `inner` to its owner.
class ActuatorNoiseDevice final : public Device {
 public:
  /// Throws std::invalid_argument if force_noise_N is negative or not finite.
  ActuatorNoiseDevice(Device& inner, double force_noise_N, std::uint64_t seed);
  DeviceInfo Info() const override { return inner_.Info(); }
  void ArmNextWrite() noexcept { armed_ = true; }

 protected:
  void DoConfigure() override;
  void DoActivate() override;
  void DoDeactivate() override;
  IoStatus DoRead(DeviceSample* out) noexcept override { return inner_.Read(out); }
  IoStatus DoWrite(double force_N) noexcept override;

 private:
  Device& inner_;
  double sigma_N_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  bool armed_ = false;
};

/// What one loop run of an excitation (or rest) law produced.
struct ExcitationLoopRun {
  LoopSummary loop;                ///< the loop's summary (reason, ticks, statistics)
  std::vector<LogRecord> records;  ///< in-memory copy of the log, tick by tick
  std::string log_path;            ///< the log file ("" when none was written)
  LogWriterSummary log;            ///< the writer's counters (zero when no file)
};

/// Runs `law` on `device` with the real-time loop for `loop_options`
/// (duration, rate, clock, safety), keeping the in-memory record and, when
/// `log_path` is not empty, writing the log file with `header` (closed with
/// the loop summary merged with `summary_extra` before returning). The law's
/// stop target is set to the loop for the run. The device is left active with
/// zero force. Throws std::runtime_error if the log cannot be created.
ExcitationLoopRun RunExcitationLoop(Device& device, ExcitationLaw& law,
                                    const LoopOptions& loop_options, const std::string& log_path,
                                    const nlohmann::json& header,
                                    const nlohmann::json& summary_extra = nlohmann::json::object());

}  // namespace hapticrig
