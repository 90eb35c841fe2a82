#include "hapticrig/excitation/excitation_law.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <utility>

#include "hapticrig/common/check.h"

namespace hapticrig {

void ExcitationLawOptions::Validate() const {
  CheckPositive(period_s, "excitation law period_s", "s");
  CheckNonNegative(centring_stiffness_N_per_m, "centring_stiffness_N_per_m", "N/m");
  CheckPositive(position_range_m, "position_range_m", "m");
  CheckNonNegative(max_force_N, "excitation law max_force_N", "N");
  if (!std::isfinite(reference_position_m)) {
    ThrowInvalid("reference_position_m must be finite, got ", reference_position_m, " m");
  }
  if (breakaway_cycles < 0) {
    ThrowInvalid("breakaway_cycles must be >= 0, got ", breakaway_cycles);
  }
  if (breakaway_cycles > 0) {
    if (breakaway_cycle_samples <= breakaway_dwell_samples) {
      ThrowInvalid("breakaway_cycle_samples = ", breakaway_cycle_samples,
                   " must exceed breakaway_dwell_samples = ", breakaway_dwell_samples);
    }
    CheckPositive(breakaway_ramp_N_per_sample, "breakaway_ramp_N_per_sample", "N");
    CheckPositive(breakaway_peak_N, "breakaway_peak_N", "N");
    CheckPositive(breakaway_motion_m, "breakaway_motion_m", "m");
  }
}

ExcitationLaw::ExcitationLaw(std::vector<double> signal_N, const ExcitationLawOptions& options)
    : u_(std::move(signal_N)), options_(options) {
  options_.Validate();
  for (std::size_t k = 0; k < u_.size(); ++k) {
    if (!std::isfinite(u_[k])) ThrowInvalid("excitation signal u[", k, "] is ", u_[k]);
  }
  Reset();
}

void ExcitationLaw::Reset() noexcept {
  k_ = 0;
  have_ref_ = !options_.reference_from_first_sample;
  x_ref_ = have_ref_ ? options_.reference_position_m : 0.0;
  left_range_ = false;
  left_time_s_ = left_offset_m_ = 0.0;
  peak_excursion_m_ = 0.0;
  clipped_ = 0;
  ramp_start_x_ = 0.0;
  ramp_done_ = false;
  breakaway_forces_.clear();
  breakaway_forces_.reserve(static_cast<std::size_t>(options_.breakaway_cycles));
  breakaway_misses_ = 0;
}

double ExcitationLaw::BreakawayForce(std::size_t k, double x_hat_m) noexcept {
  const ExcitationLawOptions& o = options_;
  const std::size_t j = (k - o.breakaway_start) / o.breakaway_cycle_samples;
  if (j >= static_cast<std::size_t>(o.breakaway_cycles)) return 0.0;
  const std::size_t i = (k - o.breakaway_start) % o.breakaway_cycle_samples;
  if (i < o.breakaway_dwell_samples) return 0.0;
  if (i == o.breakaway_dwell_samples) {  // the ramp starts from here
    ramp_start_x_ = x_hat_m;
    ramp_done_ = false;
  }
  if (ramp_done_) return 0.0;
  const double sign = j % 2 == 0 ? 1.0 : -1.0;
  const double ramp = o.breakaway_ramp_N_per_sample * static_cast<double>(i - o.breakaway_dwell_samples);
  if (std::abs(x_hat_m - ramp_start_x_) >= o.breakaway_motion_m) {
    ramp_done_ = true;
    breakaway_forces_.push_back(ramp);  // reserved in Reset: no allocation
    return 0.0;
  }
  if (ramp > o.breakaway_peak_N || i + 1 == o.breakaway_cycle_samples) {
    ramp_done_ = true;
    ++breakaway_misses_;
    return 0.0;
  }
  return sign * ramp;
}

double ExcitationLaw::Update(double x_hat_m) noexcept {
  const std::size_t k = k_++;
  if (left_range_) return 0.0;  // stopping: the loop ends at the next tick
  if (!have_ref_) {
    x_ref_ = x_hat_m;
    have_ref_ = true;
  }
  const double d = x_hat_m - x_ref_;
  peak_excursion_m_ = std::max(peak_excursion_m_, std::abs(d));
  const double R = options_.position_range_m;
  if (!(std::abs(d) <= R)) {  // also catches a NaN position
    left_range_ = true;
    left_time_s_ = static_cast<double>(k) * options_.period_s;
    left_offset_m_ = d;
    if (loop_ != nullptr) loop_->RequestStop();
    return 0.0;
  }
  const double kc = options_.centring_stiffness_N_per_m;
  const double wall = std::max(std::abs(d) - 0.7 * R, 0.0);
  const double centre = -kc * d - 20.0 * kc * wall * (d > 0.0 ? 1.0 : -1.0);
  double u = k < u_.size() ? u_[k] : 0.0;
  if (options_.breakaway_cycles > 0 && k >= options_.breakaway_start) u = BreakawayForce(k, x_hat_m);
  const double raw = u + centre;
  const double limit = options_.max_force_N;
  const double f = limit > 0.0 ? std::clamp(raw, -limit, limit) : raw;
  if (f != raw) ++clipped_;
  if (noise_ != nullptr) noise_->ArmNextWrite();
  return f;
}

ActuatorNoiseDevice::ActuatorNoiseDevice(Device& inner, double force_noise_N, std::uint64_t seed)
    : inner_(inner), sigma_N_(force_noise_N), rng_(seed ^ 0x9e3779b97f4a7c15ull) {
  CheckNonNegative(force_noise_N, "force_noise_N", "N");
}

void ActuatorNoiseDevice::DoConfigure() {
  if (inner_.state() == LifecycleState::kUnconfigured) inner_.Configure();
}

void ActuatorNoiseDevice::DoActivate() {
  if (inner_.state() == LifecycleState::kInactive) inner_.Activate();
}

void ActuatorNoiseDevice::DoDeactivate() {
  if (inner_.state() == LifecycleState::kActive) inner_.Deactivate();
}

IoStatus ActuatorNoiseDevice::DoWrite(double force_N) noexcept {
  if (armed_) {
    armed_ = false;
    if (sigma_N_ > 0.0) force_N += sigma_N_ * normal_(rng_);
  }
  return inner_.Write(force_N);
}

ExcitationLoopRun RunExcitationLoop(Device& device, ExcitationLaw& law,
                                    const LoopOptions& loop_options, const std::string& log_path,
                                    const nlohmann::json& header,
                                    const nlohmann::json& summary_extra) {
  loop_options.Validate();
  const std::uint64_t n =
      static_cast<std::uint64_t>(std::llround(loop_options.duration_s * loop_options.rate_hz));
  // Lockstep: exactly n ticks. Paced: read timeouts and rejected reports are
  // ticks too, so leave room for as many again.
  const bool lockstep = loop_options.clock == ClockSource::kLockstep;
  const std::size_t capacity = static_cast<std::size_t>(lockstep ? n + 1 : 2 * n + 1024);

  ExcitationLoopRun out;
  out.records.reserve(capacity);
  out.log_path = log_path;
  LoopOptions lo = loop_options;
  lo.time_origin_ns = MonotonicNs();
  std::unique_ptr<LogWriter> log;
  if (!log_path.empty()) {
    nlohmann::json h = header;
    h["time_origin"] = {{"clock", "CLOCK_MONOTONIC"}, {"monotonic_ns", lo.time_origin_ns}};
    LogWriterOptions wo;
    // A lockstep run pushes faster than the writer drains: hold all of it.
    if (lockstep) {
      wo.ring_capacity_records = std::max<std::size_t>(wo.ring_capacity_records, capacity);
    }
    log = std::make_unique<LogWriter>(log_path, h, wo);
  }
  law.Reset();
  RealtimeLoop loop(device, law, lo, log.get());
  loop.set_record_buffer(&out.records);
  law.set_stop_target(&loop);
  try {
    out.loop = loop.Run();
  } catch (...) {
    law.set_stop_target(nullptr);
    if (log) log->Close({{"error", "the loop did not start"}});
    throw;
  }
  law.set_stop_target(nullptr);
  if (log) {
    nlohmann::json s = out.loop.ToJson();
    s["excitation_law"] = {{"samples", law.samples()},
                           {"reference_position_m", law.reference_position_m()},
                           {"peak_excursion_m", law.peak_excursion_m()},
                           {"clipped_samples", law.clipped_samples()},
                           {"left_range", law.left_range()},
                           {"left_range_time_s", law.left_range_time_s()},
                           {"left_range_offset_m", law.left_range_offset_m()}};
    if (summary_extra.is_object()) s.update(summary_extra);
    out.log = log->Close(s);
  }
  return out;
}

}  // namespace hapticrig
