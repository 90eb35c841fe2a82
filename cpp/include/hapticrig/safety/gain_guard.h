#pragma once
/// @file
/// GainGuard: the loop part that enforces a gains envelope (gains.json).
///
/// Before the first tick (Admit, before the device is activated, so before
/// any force) it checks the envelope's binding (the device serial, the model
/// file the user names) and the law's gains (K, B, f0, n); any violation
/// refuses the run with GainsRefused naming the limit, unless `unsafe`, which
/// is then recorded (HeaderJson / SummaryJson: "unsafe": true and what was
/// outside). A malformed envelope file is refused when the guard is built
/// (EnvelopeError), `unsafe` or not: drop the file instead.
///
/// During the run the gains may change on a schedule (GainStep: a step at
/// t_s, or a linear ramp of K and B over ramp_s with f0 and n switched at
/// t_s). Each change is checked in the tick before it takes effect
/// (OnTick, noexcept, no allocation): a change outside the envelope keeps the
/// last allowed gains and is logged (record flag kFlagGainRefused, an event in
/// SummaryJson); an allowed one is applied through ControlLaw::SetGains and
/// flagged kFlagGainChanged. Under `unsafe` an outside change is applied and
/// logged as such. Without an envelope the schedule runs unchecked.
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "hapticrig/control/control_law.h"
#include "hapticrig/device/device.h"
#include "hapticrig/safety/gains_envelope.h"

namespace hapticrig {

/// The run was refused: gains outside the envelope or the envelope bound to
/// another device or model (the message names every violation and the way past).
class GainsRefused : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// A change of gains during the run.
struct GainStep {
  double t_s = 0.0;             ///< when [s] from the run start, >= 0, ascending
  SpringDamperGains gains;      ///< the gains from then on
  double ramp_s = 0.0;          ///< > 0: K and B ramp linearly to `gains` over this long [s]
};

/// A schedule from JSON: a list, or {"steps": [...]}, of objects with t_s and
/// any of K_N_per_m, B_Ns_per_m, f0_Hz, n, ramp_s (a missing gain keeps the
/// previous step's, the first step's the law's `start`). Throws
/// std::invalid_argument naming `source`, the step and the field.
std::vector<GainStep> ParseGainSchedule(const nlohmann::json& j, const std::string& source,
                                        const SpringDamperGains& start);

struct GainGuardOptions {
  std::string envelope_path;       ///< gains.json; "" = none (a schedule runs unchecked)
  bool unsafe = false;             ///< run (and apply changes) outside the envelope, logged
  std::string model_file;          ///< model file the user names for the run ("" = none)
  std::optional<DeviceModel> model;  ///< a model named otherwise (a shipped name), no file
  std::vector<GainStep> schedule;  ///< gain changes during the run
  /// Print an unsafe run's violations to stderr as it starts (they are in the
  /// summary's warnings either way); off when the caller prints its own.
  bool print_warnings = true;
  /// Throws std::invalid_argument naming the bad step and field.
  void Validate() const;
  bool active() const { return !envelope_path.empty() || !schedule.empty(); }
};

class GainGuard {
 public:
  /// Loads the envelope (EnvelopeError when malformed) and validates the schedule.
  explicit GainGuard(const GainGuardOptions& options);

  /// Before the first tick: the binding (device serial, model file) and the
  /// law's gains; expands the schedule to one change per tick at `rate_hz`.
  /// Throws GainsRefused (unless unsafe) and std::invalid_argument when a
  /// schedule is given for a law without spring-damper gains.
  void Admit(const DeviceInfo& device, ControlLaw& law, double rate_hz);
  bool admitted() const noexcept { return law_ != nullptr; }

  /// In the tick, before the law's update: applies (or refuses) the changes
  /// due at `tick`; returns the record flags (kFlagGainChanged/Refused).
  std::uint32_t OnTick(std::uint64_t tick) noexcept;

  /// For the log header: envelope (file, schema, hashes), unsafe, the
  /// admission check (inside, violations, region, limit) and the schedule.
  nlohmann::json HeaderJson() const;
  /// For the run summary: the header's members plus the changes applied and
  /// refused, their events (the first 100) and the gains in force at the end.
  nlohmann::json SummaryJson() const;
  std::uint64_t changes_applied() const noexcept { return applied_; }
  std::uint64_t changes_refused() const noexcept { return refused_; }
  bool unsafe() const noexcept { return options_.unsafe; }
  const GainsEnvelope* envelope() const noexcept { return envelope_ ? &*envelope_ : nullptr; }

 private:
  struct Change {
    std::uint64_t tick;
    SpringDamperGains gains;
    std::uint32_t step;  // index in the schedule
  };
  struct Event {
    std::uint64_t tick;
    std::uint32_t step;
    SpringDamperGains requested;
    bool applied;
    bool inside;          // false: outside the envelope (or rejected by the law)
    bool law_rejected;
  };
  GainGuardOptions options_;
  std::optional<GainsEnvelope> envelope_;
  ControlLaw* law_ = nullptr;
  double rate_hz_ = 0.0;
  bool has_gains_ = false;
  SpringDamperGains initial_{}, current_{};
  std::vector<std::string> violations_;  // admission
  EnvelopeCheck initial_check_;
  std::vector<Change> changes_;
  std::size_t next_ = 0;
  std::vector<Event> events_;            // preallocated: one per change at most
  std::uint64_t applied_ = 0, refused_ = 0;
  bool last_refused_ = false;            // a ramp's refusals after the first are counted only
};

}  // namespace hapticrig
