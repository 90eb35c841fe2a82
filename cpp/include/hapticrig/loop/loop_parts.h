#pragma once
/// @file
/// The named parts of the real-time loop's body (realtime_loop.h), after
/// ros2_control's read -> update -> write, then bookkeeping:
///
///   while (pacer.More()):
///     start = pacer.Wait()                      pacing (TickPacer)
///     core.Tick()                               read -> update -> write (LoopCore)
///     sequence.Observe(), latency.OnSample()    sequence tracking, echo latency
///     MakeLogRecord() -> log                    the log record
///     stop.Check() -> break                     the stop decision (StopRule)
///     pacer.Advance()                           the next deadline / report
///
/// Every part is noexcept, allocates nothing after construction and does no
/// I/O beyond the pacer's sleep, so each may run inside the tick; the loop
/// bench (cpp/bench/loop_bench.cc) runs the same parts.
#include <signal.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/logging/log_record.h"
#include "hapticrig/loop/loop_core.h"
#include "hapticrig/loop/loop_statistics.h"

namespace hapticrig {

enum class ClockSource : std::uint8_t { kHost, kDevice, kLockstep };

enum class StopReason : std::uint8_t {
  kCompleted,     ///< all N deadlines/reports done
  kInterrupted,   ///< SIGINT / SIGTERM
  kStopRequested, ///< RequestStop() from another thread
  kInstability,   ///< the instability detector tripped
  kDisconnected,  ///< the device went away
  kDeviceError,   ///< protocol error, fault, refused or invalid command
  kWatchdog,      ///< no fresh sample for watchdog_s
  kLogFailed,     ///< the log writer could not write (disk full, I/O error)
};

namespace detail {
extern std::atomic<int> g_stop_signal;  // set by SignalScope's handler
}  // namespace detail

/// SIGINT/SIGTERM while a SignalScope is alive: the signal number, 0 for none.
/// Inline: the loop asks twice a tick.
inline int PendingStopSignal() noexcept {
  return detail::g_stop_signal.load(std::memory_order_relaxed);
}

/// Installs SIGINT/SIGTERM handlers that set PendingStopSignal(); restores
/// the previous handlers at scope exit. `on` false: does nothing.
class SignalScope {
 public:
  explicit SignalScope(bool on);
  ~SignalScope();
  SignalScope(const SignalScope&) = delete;
  SignalScope& operator=(const SignalScope&) = delete;

 private:
  bool on_;
  struct sigaction old_int_{};
  struct sigaction old_term_{};
};

/// Pacing: when each tick starts and which deadline (report) it serves.
///  - host:     deadlines t_k = t_0 + k T slept to on CLOCK_MONOTONIC
///              (next += T, never a relative sleep); a tick that ends past the
///              next deadline skips the deadlines already gone (overruns);
///  - device:   no sleep (Read waits for the report); k follows the report sequence;
///  - lockstep: no sleep, k + 1 per tick.
class TickPacer {
 public:
  TickPacer(ClockSource clock, std::int64_t period_ns, std::uint64_t deadlines) noexcept
      : clock_(clock), period_ns_(period_ns), n_(deadlines) {}
  /// Starts the deadlines at t0 [ns, CLOCK_MONOTONIC].
  void Begin(std::int64_t t0_ns) noexcept { next_ = t0_ns; }
  bool More() const noexcept { return k_ < n_; }
  /// Host clock: sleeps to the next deadline (returns early on a stop
  /// signal) and records how late it woke. Returns the tick's start [ns].
  /// Lockstep: no wait, and no clock read either: a tick starts when the
  /// previous one ended (the `now_ns` given to Advance; t0 for the first),
  /// so a simulated tick reads the clock once, at its end.
  std::int64_t Wait(LoopStatistics* stats) noexcept {
    return clock_ == ClockSource::kLockstep ? next_ : WaitPaced(stats);
  }
  /// After a tick that goes on: the next deadline (report). `fresh` is true
  /// when the tick read a sample, `tick_index` the index it was logged under.
  /// Host overruns are added to *overruns and *late_ticks and flag the next tick.
  void Advance(std::int64_t now_ns, bool fresh, std::uint64_t tick_index, std::uint64_t* overruns,
               std::uint64_t* late_ticks, std::uint32_t* next_flags) noexcept {
    if (clock_ == ClockSource::kLockstep) {
      ++k_;
      next_ = now_ns;
    } else {
      AdvancePaced(now_ns, fresh, tick_index, overruns, late_ticks, next_flags);
    }
  }
  /// After the last tick (a stop): deadlines elapsed include that tick.
  void Finish(std::uint64_t tick_index) noexcept {
    k_ = clock_ == ClockSource::kDevice ? tick_index + 1 : k_ + 1;
  }
  std::uint64_t deadline() const noexcept { return k_; }  ///< k: deadlines (reports) elapsed
  ClockSource clock() const noexcept { return clock_; }

 private:
  ClockSource clock_;
  std::int64_t period_ns_;
  std::uint64_t n_;
  std::int64_t next_ = 0;  // host: the coming deadline; lockstep: the previous tick's end
  std::uint64_t k_ = 0;
  // The host and device clocks' Wait and Advance (the lockstep ones are inline).
  std::int64_t WaitPaced(LoopStatistics* stats) noexcept;
  void AdvancePaced(std::int64_t now_ns, bool fresh, std::uint64_t tick_index,
                    std::uint64_t* overruns, std::uint64_t* late_ticks,
                    std::uint32_t* next_flags) noexcept;
};

/// Sequence tracking of the device's reports (serial-number arithmetic).
/// A repeated or backward sequence, or one that jumps by more than
/// `max_step` reports, is a fault (the run stops, force zero); smaller gaps
/// are lost reports.
class SequenceTracker {
 public:
  explicit SequenceTracker(std::uint32_t max_step) noexcept : max_step_(max_step) {}
  /// max_step for a watchdog of watchdog_s at rate_hz: more reports missing
  /// than the watchdog allows is a fault (at least 2).
  static std::uint32_t MaxStepFor(double watchdog_s, double rate_hz) noexcept;
  struct Step {
    std::uint64_t index = 0;    ///< reports since the first: seq - seq_0
    std::uint32_t skipped = 0;  ///< reports lost before this one (0: consecutive)
    bool fault = false;         ///< repeated, backward or too large a jump (see message())
  };
  /// One fresh report's sequence number (inline: the next report in order,
  /// or a small gap; the first report and a fault go out of line).
  Step Observe(std::uint32_t sequence) noexcept {
    const std::uint32_t step = sequence - prev_;  // unsigned: wraps correctly
    if (!have_ || step == 0 || step > max_step_) return ObserveFirstOrFault(sequence);
    Step s;
    s.skipped = step - 1;
    s.index = sequence - first_;
    prev_ = sequence;
    return s;
  }
  /// The fault, one sentence ("" before one): a member buffer, no allocation.
  const char* message() const noexcept { return message_; }

 private:
  std::uint32_t max_step_;
  bool have_ = false;
  std::uint32_t first_ = 0, prev_ = 0;
  char message_[160] = "";
  Step ObserveFirstOrFault(std::uint32_t sequence) noexcept;
};

/// Round-trip latency: the host time from writing command c to the first
/// report that echoes c, for the last 1024 commands.
class EchoLatency {
 public:
  EchoLatency() : written_at_ns_(kSlots, 0) {}
  /// A fresh report echoing command `echoed` arrived at `fresh_at_ns`.
  void OnSample(std::uint32_t echoed, std::int64_t fresh_at_ns, LoopStatistics* stats) noexcept;
  /// A command was written (accepted) at `written_ns`.
  void OnWrite(std::int64_t written_ns) noexcept;

 private:
  static constexpr std::uint32_t kSlots = 1024;
  std::vector<std::int64_t> written_at_ns_;
  std::uint32_t written_ = 0;
  std::uint32_t last_echo_ = 0;
};

/// LogFlag bits of a tick from its read and write status.
inline std::uint32_t TickFlags(const TickRecord& tr) noexcept {
  std::uint32_t flags = tr.filter_flags;
  if (tr.read_status == IoStatus::kTimeout) {
    flags |= kFlagReadTimeout;
  } else if (tr.read_status != IoStatus::kOk) {
    flags |= kFlagReadError;
  }
  if (tr.write_status != IoStatus::kOk && tr.write_status != IoStatus::kTimeout) {
    flags |= kFlagWriteError;
  }
  return flags;
}

/// The log record of one tick (not sealed: LogWriter::Push seals; a copy kept
/// elsewhere is sealed with SealRecord). host_time_ns counts from the time
/// origin; compute_ns [ns] is clipped to [0, 2^32 - 1].
LogRecord MakeLogRecord(const TickRecord& tr, std::int64_t host_time_ns, std::uint64_t tick,
                        std::uint32_t flags, std::int64_t compute_ns) noexcept;

/// The stop decision after each tick: the first way out that applies, in
/// this order — a sequence fault, a failed log write, a safety trip, a device
/// error (beyond max_consecutive_protocol_errors rejected reports in a row),
/// the watchdog (no fresh sample for watchdog_ns).
class StopRule {
 public:
  StopRule(int max_consecutive_protocol_errors, std::int64_t watchdog_ns,
           std::int64_t t0_ns) noexcept
      : max_protocol_streak_(max_consecutive_protocol_errors),
        watchdog_ns_(watchdog_ns),
        last_fresh_ns_(t0_ns) {}
  /// The tick read a fresh sample at `t_ns`.
  void NoteFresh(std::int64_t t_ns) noexcept { last_fresh_ns_ = t_ns; }
  struct Inputs {
    IoStatus status = IoStatus::kOk;        ///< LoopCore::Tick's result
    const TickRecord* tick = nullptr;
    const char* sequence_fault = nullptr;   ///< null or "" for none
    bool log_failed = false;
    bool safety_tripped = false;
    bool safety_sample_fault = false;
    const char* safety_message = "";
    std::uint64_t tick_index = 0;
    std::int64_t now_ns = 0;
  };
  /// True when the run must stop; then *reason and message() say why.
  /// Inline: a tick that read and wrote, with no fault, trip or stale
  /// sample (every tick of a run that goes on normally); the rest out of line.
  bool Check(const Inputs& in, StopReason* reason) noexcept {
    const bool quiet = (in.sequence_fault == nullptr || in.sequence_fault[0] == '\0') &&
                       !in.log_failed && !in.safety_tripped && in.status == IoStatus::kOk &&
                       in.tick->read_status == IoStatus::kOk &&
                       in.now_ns - last_fresh_ns_ <= watchdog_ns_;
    if (quiet) {
      protocol_streak_ = 0;
      return false;
    }
    return CheckEach(in, reason);
  }
  const char* message() const noexcept { return message_; }
  std::uint64_t protocol_errors() const noexcept { return protocol_errors_; }

 private:
  int max_protocol_streak_;
  std::int64_t watchdog_ns_;
  std::int64_t last_fresh_ns_;
  int protocol_streak_ = 0;
  std::uint64_t protocol_errors_ = 0;
  char message_[320] = "";
  bool CheckEach(const Inputs& in, StopReason* reason) noexcept;  // every way out, in order
};

}  // namespace hapticrig
