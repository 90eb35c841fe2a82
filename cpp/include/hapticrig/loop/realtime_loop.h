#pragma once
/// @file
/// The paced loop around LoopCore::Tick (read -> law -> safety -> write).
///
/// Its body reads like ros2_control's: pacing, read -> update -> write, then
/// bookkeeping (sequence tracking, echo latency, statistics, the log record)
/// and the stop decision, each a named part of loop_parts.h.
///
/// Clocks (ClockSource):
///  - kHost: deadlines t_k = t_0 + k T on CLOCK_MONOTONIC, slept to with
///    clock_nanosleep(TIMER_ABSTIME) (next += T, never a relative sleep). A tick
///    that ends after the next deadline has overrun: the deadlines it covered
///    get no tick and are counted in `overruns`, so ticks + overruns = N.
///  - kDevice: the tick is the arrival of a fresh device report (Read blocks
///    or polls until one arrives). Reports skipped by the device sequence are
///    counted as overruns, so samples + overruns = reports elapsed: N, or more
///    when the reports just before the N-th were lost and the first report
///    to arrive is already past it (it is still a real tick, and logged).
///    A Read that ends without a report (timeout, rejected report) is a tick
///    too (logged, flagged, tick index = the next expected report), so
///    ticks = samples + read_timeouts + protocol_errors.
///  - kLockstep: no pacing, N ticks as fast as possible (the simulator): two
///    clock reads per tick (its start and end: host_time_ns, compute_ns, the
///    watchdog), compute statistics only (no period, wake-up or latency).
/// with N = round(duration_s · rate_hz).
///
/// The tick does no allocation, takes no lock, throws nothing and does no I/O:
/// records go to the LogWriter's lock-free ring, statistics to preallocated
/// histograms. On every way out (completion, instability, device error or
/// disconnection, watchdog, SIGINT/SIGTERM, RequestStop, a repeated or
/// backward report sequence or one that jumps by more than watchdog_s · rate
/// reports, a sample fault of the SafetyMonitor, a failed log write) the device is sent
/// zero force before Run returns; the caller then closes the log.
///
/// Optional real-time setup (SCHED_FIFO, mlockall, CPU affinity): a request
/// that is not permitted prints one warning line saying what to change, and
/// the loop carries on without it. The thread's timer slack is set to 1 ns for
/// the run (restored after), so clock_nanosleep wakes at the deadline.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "hapticrig/control/control_law.h"
#include "hapticrig/device/device.h"
#include "hapticrig/logging/log_writer.h"
#include "hapticrig/loop/loop_core.h"
#include "hapticrig/loop/loop_parts.h"
#include "hapticrig/loop/loop_statistics.h"
#include "hapticrig/safety/gain_guard.h"
#include "hapticrig/safety/safety_monitor.h"

namespace hapticrig {

const char* ToString(ClockSource clock) noexcept;
/// "host", "device" or "lockstep"; throws std::invalid_argument otherwise.
ClockSource ParseClockSource(const std::string& name);

const char* ToString(StopReason reason) noexcept;

struct RealtimeOptions {
  int fifo_priority = 0;     ///< SCHED_FIFO priority 1..99; 0 = normal scheduling
  bool lock_memory = false;  ///< mlockall(MCL_CURRENT | MCL_FUTURE)
  int cpu = -1;              ///< pin the loop thread to this CPU; -1 = no pinning
  bool print_warnings = true;///< print refused requests to stderr (one line each)
};

struct LoopOptions {
  double rate_hz = 1000.0;             ///< loop rate [Hz], 250..10000 (lockstep: any > 0)
  double duration_s = 10.0;            ///< run length [s]; N = round(duration_s · rate_hz)
  ClockSource clock = ClockSource::kHost;
  double watchdog_s = 0.1;             ///< stop if no fresh sample for this long [s]
  /// A rejected (malformed) report is a tick without a fresh sample, with
  /// zero force commanded for that tick (LoopCore); the run stops when more
  /// than this many arrive in a row (0: stop on the first).
  int max_consecutive_protocol_errors = 3;
  bool handle_signals = true;          ///< SIGINT/SIGTERM stop the loop cleanly
  /// CLOCK_MONOTONIC [ns] that logged host times count from; 0 = the loop start.
  /// Put the same value in the log header so host times can be related to it.
  std::int64_t time_origin_ns = 0;
  bool enable_safety = true;           ///< run the SafetyMonitor between law and device
  /// Read the host clock every tick of a lockstep run (default). false, and
  /// only when the run writes no log file: the lockstep tick's times are its
  /// virtual ones, tick k starting at k / rate_hz after the loop start (the
  /// records' host_time_ns; compute_ns 0; checksum 0, as such records are
  /// never written to a log; no compute statistics; the
  /// watchdog counts virtual time, in which a simulated device is never
  /// stale). The law, the safety monitor and every force are unchanged: an
  /// experiment's trials, which keep only positions and forces, skip two
  /// clock reads' worth of work per tick. Ignored on a paced clock and when
  /// a log is written (a log always has the host times).
  bool lockstep_timing = true;
  SafetyOptions safety;                ///< period_s is set from rate_hz
  RealtimeOptions realtime;
  /// The gains envelope the loop enforces and the gain schedule (GainGuard):
  /// with an envelope the run is refused before any force when the law's gains
  /// are outside it or it is bound to another device or model, unless unsafe.
  GainGuardOptions gains;
  /// Throws std::invalid_argument naming the bad field.
  void Validate() const;
};

struct LoopSummary {
  StopReason reason = StopReason::kCompleted;
  std::string message;                 ///< one sentence on why the run ended
  std::string device_diagnostics;      ///< Device::Diagnostics() at the stop ("" if none)
  bool usable = false;                 ///< completed, or stopped on request, with force zeroed
  std::uint64_t deadlines_planned = 0; ///< N
  std::uint64_t deadlines_elapsed = 0; ///< deadlines (reports) that passed before the stop
  std::uint64_t ticks = 0;             ///< ticks that ran (= records pushed)
  std::uint64_t samples = 0;           ///< ticks that read a fresh sample
  std::uint64_t overruns = 0;          ///< deadlines with no tick (device: skipped reports)
  std::uint64_t late_ticks = 0;        ///< ticks that ended past the next deadline
  std::uint64_t read_timeouts = 0;
  std::uint64_t protocol_errors = 0;   ///< rejected reports (each zeroed the force once)
  std::uint64_t saturated_ticks = 0;
  std::uint64_t brake_ticks = 0;
  std::uint64_t log_ring_dropped = 0;  ///< records the ring could not take
  double elapsed_s = 0.0;              ///< wall time of the run [s]
  double last_force_command_N = 0.0;   ///< force of the last tick before the final zero [N]
  bool force_zeroed = false;           ///< SafeStop was sent at the end
  std::vector<std::string> warnings;   ///< real-time requests refused; an unsafe run's violations
  std::uint64_t gain_changes_applied = 0;  ///< scheduled gain changes that took effect
  std::uint64_t gain_changes_refused = 0;  ///< changes refused (the last allowed gains stayed)
  nlohmann::json gains;                ///< GainGuard::SummaryJson(), null without envelope/schedule
  LoopStatistics statistics{1000000, false, false};  // no histograms until Run
  nlohmann::json ToJson() const;
  std::string Report() const;          ///< multi-line end-of-run printout
};

/// The four columns of the records a caller that needs positions and forces
/// only keeps, in place of whole LogRecords (an experiment's trial): entry i
/// holds the i-th record's tick, x_hat_m, force_command_N and flags, the
/// same values the LogRecord would hold. Fixed capacity, allocated once
/// (not zeroed); the tick writes an entry while there is room and never
/// allocates.
class RecordColumns {
 public:
  /// Room for `capacity` ticks.
  explicit RecordColumns(std::size_t capacity)
      : capacity_(capacity),
        tick_(new std::uint64_t[capacity]),
        x_hat_m_(new double[capacity]),
        force_command_N_(new double[capacity]),
        flags_(new std::uint32_t[capacity]) {}
  void Push(std::uint64_t tick, double x_hat_m, double force_command_N,
            std::uint32_t flags) noexcept {
    if (size_ == capacity_) return;
    tick_[size_] = tick;
    x_hat_m_[size_] = x_hat_m;
    force_command_N_[size_] = force_command_N;
    flags_[size_] = flags;
    ++size_;
  }
  std::size_t size() const noexcept { return size_; }
  std::size_t capacity() const noexcept { return capacity_; }
  const std::uint64_t* tick() const noexcept { return tick_.get(); }
  const double* x_hat_m() const noexcept { return x_hat_m_.get(); }
  const double* force_command_N() const noexcept { return force_command_N_.get(); }
  const std::uint32_t* flags() const noexcept { return flags_.get(); }

 private:
  std::size_t capacity_;
  std::size_t size_ = 0;
  std::unique_ptr<std::uint64_t[]> tick_;
  std::unique_ptr<double[]> x_hat_m_;
  std::unique_ptr<double[]> force_command_N_;
  std::unique_ptr<std::uint32_t[]> flags_;
};

class RealtimeLoop {
 public:
  /// `device` and `law` (and `log`, which may be null) must outlive the loop.
  /// Throws std::invalid_argument for bad options.
  RealtimeLoop(Device& device, ControlLaw& law, const LoopOptions& options,
               LogWriter* log = nullptr);

  /// Runs to the end (see the file comment). The device is configured and
  /// activated if it is not yet; it is left active with zero force. Throws
  /// only before the first tick (lifecycle errors, GainsRefused).
  LoopSummary Run();

  /// The gains envelope check (GainGuard::Admit) before any force: configures
  /// the device if needed and returns what the log header should record
  /// (GainGuard::HeaderJson(); null without envelope or schedule). Run() calls
  /// it when the caller has not. Throws GainsRefused naming the violations.
  nlohmann::json Admit();

  /// The log to write (replaces the constructor's), e.g. opened after Admit()
  /// so that its header records the envelope check. Call before Run().
  void set_log(LogWriter* log) noexcept { log_ = log; }

  /// Thread-safe, async-signal-safe: ends the run at the next tick.
  void RequestStop() noexcept { stop_.store(true, std::memory_order_relaxed); }

  const LoopOptions& options() const noexcept { return options_; }

  /// Optional in-memory copy of the log: every record the loop logs (sealed,
  /// identical to what LogWriter::Push receives) is also appended to
  /// `records` while it has spare capacity (reserve before Run: the tick never
  /// allocates, records beyond the capacity are not kept). Works with or
  /// without a LogWriter; null (the default) disables it. Must outlive Run.
  void set_record_buffer(std::vector<LogRecord>* records) noexcept { records_ = records; }

  /// Optional columns of the records (RecordColumns): tick, x_hat_m,
  /// force_command_N and flags of every record the loop logs, without
  /// assembling the record when nothing else needs it. Works with or
  /// without a log and a record buffer; null (the default) disables it.
  /// Must outlive Run.
  void set_record_columns(RecordColumns* columns) noexcept { columns_ = columns; }

 private:
  Device& device_;
  ControlLaw& law_;
  LoopOptions options_;
  LogWriter* log_;
  std::vector<LogRecord>* records_ = nullptr;
  RecordColumns* columns_ = nullptr;
  std::unique_ptr<GainGuard> guard_;  // null without envelope or schedule
  std::atomic<bool> stop_{false};
};

}  // namespace hapticrig
