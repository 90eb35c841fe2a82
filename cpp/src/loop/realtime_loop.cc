#include "hapticrig/loop/realtime_loop.h"

#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include "hapticrig/common/check.h"

namespace hapticrig {

const char* ToString(ClockSource clock) noexcept {
  switch (clock) {
    case ClockSource::kHost: return "host";
    case ClockSource::kDevice: return "device";
    case ClockSource::kLockstep: return "lockstep";
  }
  return "unknown";
}

ClockSource ParseClockSource(const std::string& name) {
  if (name == "host") return ClockSource::kHost;
  if (name == "device") return ClockSource::kDevice;
  if (name == "lockstep") return ClockSource::kLockstep;
  ThrowInvalid("clock must be 'host', 'device' or 'lockstep', got '", name, "'");
}

const char* ToString(StopReason reason) noexcept {
  switch (reason) {
    case StopReason::kCompleted: return "completed";
    case StopReason::kInterrupted: return "interrupted";
    case StopReason::kStopRequested: return "stop requested";
    case StopReason::kInstability: return "instability";
    case StopReason::kDisconnected: return "disconnected";
    case StopReason::kDeviceError: return "device error";
    case StopReason::kWatchdog: return "watchdog";
    case StopReason::kLogFailed: return "log failed";
  }
  return "unknown";
}

void LoopOptions::Validate() const {
  CheckPositive(rate_hz, "loop rate rate_hz", "Hz");
  if (clock != ClockSource::kLockstep && (rate_hz < 250.0 || rate_hz > 10000.0)) {
    ThrowInvalid("loop rate must be in [250, 10000] Hz for a paced loop, got ", rate_hz,
                 " Hz (use the lockstep clock for other rates)");
  }
  CheckPositive(duration_s, "duration_s", "s");
  CheckPositive(watchdog_s, "watchdog_s", "s");
  if (max_consecutive_protocol_errors < 0) {
    ThrowInvalid("max_consecutive_protocol_errors must be >= 0, got ",
                 max_consecutive_protocol_errors);
  }
  if (realtime.fifo_priority < 0 || realtime.fifo_priority > 99) {
    ThrowInvalid("SCHED_FIFO priority must be 0 (off) or 1..99, got ", realtime.fifo_priority);
  }
  if (realtime.cpu < -1) ThrowInvalid("cpu must be -1 (no pinning) or >= 0, got ", realtime.cpu);
  SafetyOptions s = safety;
  s.period_s = 1.0 / rate_hz;
  s.Validate();
  gains.Validate();
}

namespace {

// Applies the real-time requests; undoes them at scope exit.
class RealtimeScope {
 public:
  RealtimeScope(const RealtimeOptions& o, std::vector<std::string>* warnings) {
    auto warn = [&](const std::string& w) {
      warnings->push_back(w);
      if (o.print_warnings) std::fprintf(stderr, "hapticrig: warning: %s\n", w.c_str());
    };
    self_ = pthread_self();
    // Wake at the deadline, not up to 50 µs later (the default timer slack).
    old_slack_ = prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0);
    if (old_slack_ > 1) prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0);
    if (o.cpu >= 0) {
      if (pthread_getaffinity_np(self_, sizeof(old_cpus_), &old_cpus_) == 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(o.cpu, &set);
        const int rc = pthread_setaffinity_np(self_, sizeof(set), &set);
        if (rc == 0) {
          pinned_ = true;
        } else {
          warn("cannot pin the loop to CPU " + std::to_string(o.cpu) + " (" +
               std::strerror(rc) + "); choose a CPU this process may use (see `taskset -p $$`)"
               " or drop --cpu; continuing unpinned");
        }
      }
    }
    if (o.lock_memory) {
      if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
        locked_ = true;
      } else {
        warn(std::string("mlockall failed (") + std::strerror(errno) +
             "); raise 'ulimit -l' (memlock in /etc/security/limits.conf) or grant "
             "CAP_IPC_LOCK; continuing with pageable memory");
      }
    }
    if (o.fifo_priority > 0) {
      if (pthread_getschedparam(self_, &old_policy_, &old_param_) == 0) {
        sched_param p{};
        p.sched_priority = o.fifo_priority;
        const int rc = pthread_setschedparam(self_, SCHED_FIFO, &p);
        if (rc == 0) {
          fifo_ = true;
        } else {
          warn("SCHED_FIFO priority " + std::to_string(o.fifo_priority) + " refused (" +
               std::strerror(rc) + "); run as root, `setcap cap_sys_nice+ep` the Python binary"
               ", or set 'rtprio' in /etc/security/limits.conf; continuing at normal priority");
        }
      }
    }
  }
  ~RealtimeScope() {
    if (old_slack_ > 1) prctl(PR_SET_TIMERSLACK, static_cast<unsigned long>(old_slack_), 0, 0, 0);
    if (fifo_) pthread_setschedparam(self_, old_policy_, &old_param_);
    if (locked_) munlockall();
    if (pinned_) pthread_setaffinity_np(self_, sizeof(old_cpus_), &old_cpus_);
  }

 private:
  pthread_t self_{};
  int old_slack_ = -1;
  cpu_set_t old_cpus_{};
  int old_policy_ = SCHED_OTHER;
  sched_param old_param_{};
  bool pinned_ = false, locked_ = false, fifo_ = false;
};

}  // namespace

nlohmann::json LoopSummary::ToJson() const {
  return {{"reason", ToString(reason)},
          {"message", message},
          {"device_diagnostics", device_diagnostics},
          {"usable", usable},
          {"deadlines_planned", deadlines_planned},
          {"deadlines_elapsed", deadlines_elapsed},
          {"ticks", ticks},
          {"samples", samples},
          {"overruns", overruns},
          {"late_ticks", late_ticks},
          {"read_timeouts", read_timeouts},
          {"protocol_errors", protocol_errors},
          {"saturated_ticks", saturated_ticks},
          {"brake_ticks", brake_ticks},
          {"log_ring_dropped", log_ring_dropped},
          {"elapsed_s", elapsed_s},
          {"last_force_command_N", last_force_command_N},
          {"force_zeroed", force_zeroed},
          {"warnings", warnings},
          {"gain_changes_applied", gain_changes_applied},
          {"gain_changes_refused", gain_changes_refused},
          {"gains", gains},
          {"statistics", statistics.ToJson()}};
}

std::string LoopSummary::Report() const {
  // The message may carry the device's diagnostics: it goes first, unbounded.
  std::string out = std::string("run ") + ToString(reason) + ": " + message + "\n";
  char line[512];
  std::snprintf(line, sizeof(line),
                "  ticks %llu (%llu with a fresh sample) of %llu deadlines "
                "(overruns %llu, late %llu, read timeouts %llu, rejected reports %llu), %.3f s; "
                "saturated %llu, braking %llu, log ring dropped %llu; force zeroed: %s\n",
                (unsigned long long)ticks, (unsigned long long)samples,
                (unsigned long long)deadlines_elapsed, (unsigned long long)overruns,
                (unsigned long long)late_ticks, (unsigned long long)read_timeouts,
                (unsigned long long)protocol_errors, elapsed_s,
                (unsigned long long)saturated_ticks, (unsigned long long)brake_ticks,
                (unsigned long long)log_ring_dropped, force_zeroed ? "yes" : "NO");
  out += line;
  if (!gains.is_null()) {
    const bool unsafe = gains.value("unsafe", false);
    std::snprintf(line, sizeof(line), "  gains: %s%s; changes applied %llu, refused %llu\n",
                  gains["envelope"].is_null() ? "no envelope" : "checked against the envelope",
                  unsafe ? " (UNSAFE: outside gains allowed)" : "",
                  (unsigned long long)gain_changes_applied,
                  (unsigned long long)gain_changes_refused);
    out += line;
  }
  if (!device_diagnostics.empty() && message.find(device_diagnostics) == std::string::npos) {
    out += "  device: " + device_diagnostics + "\n";
  }
  return out + statistics.Report();
}

RealtimeLoop::RealtimeLoop(Device& device, ControlLaw& law, const LoopOptions& options,
                           LogWriter* log)
    : device_(device), law_(law), options_(options), log_(log) {
  options_.Validate();
  options_.safety.period_s = 1.0 / options_.rate_hz;
  if (options_.gains.active()) guard_ = std::make_unique<GainGuard>(options_.gains);
}

nlohmann::json RealtimeLoop::Admit() {
  if (guard_ == nullptr) return nullptr;
  if (device_.state() == LifecycleState::kUnconfigured) device_.Configure();
  guard_->Admit(device_.Info(), law_, options_.rate_hz);
  return guard_->HeaderJson();
}

LoopSummary RealtimeLoop::Run() {
  const LoopOptions& o = options_;
  const std::int64_t period_ns = static_cast<std::int64_t>(std::llround(1e9 / o.rate_hz));
  const std::uint64_t n_planned =
      static_cast<std::uint64_t>(std::llround(o.duration_s * o.rate_hz));

  LoopSummary sum;
  const bool lockstep = o.clock == ClockSource::kLockstep;
  // A lockstep run without a log may count virtual time (LoopOptions::lockstep_timing).
  const bool virtual_time = lockstep && !o.lockstep_timing && log_ == nullptr;
  sum.statistics = LoopStatistics(period_ns, !lockstep, !virtual_time);
  sum.deadlines_planned = n_planned;
  // The gains envelope: refused before the device is activated (before any force).
  if (guard_ != nullptr && !guard_->admitted()) Admit();
  if (guard_ != nullptr && guard_->unsafe()) {
    for (const std::string& v : guard_->HeaderJson()["check"].value("violations",
                                                                    std::vector<std::string>{})) {
      sum.warnings.push_back("--unsafe: running outside the envelope: " + v);
      if (o.realtime.print_warnings && o.gains.print_warnings) {
        std::fprintf(stderr, "hapticrig: warning: %s\n", sum.warnings.back().c_str());
      }
    }
  }
  if (guard_ != nullptr && guard_->envelope() == nullptr && !o.gains.schedule.empty()) {
    sum.warnings.push_back("a gain schedule without a gains envelope: its changes are applied "
                           "unchecked; give the envelope (gains.json) to have each one checked");
    if (o.realtime.print_warnings) {
      std::fprintf(stderr, "hapticrig: warning: %s\n", sum.warnings.back().c_str());
    }
  }
  if (device_.state() == LifecycleState::kUnconfigured) device_.Configure();
  if (device_.state() == LifecycleState::kInactive) device_.Activate();
  if (device_.state() != LifecycleState::kActive) {
    throw std::runtime_error(std::string("loop: the device must be active, it is ") +
                             ToString(device_.state()));
  }

  SafetyOptions safety = o.safety;
  if (safety.max_force_N == 0.0) safety.max_force_N = device_.Info().max_force_N;
  SafetyMonitor monitor(safety);
  LoopCore core(device_, law_, o.enable_safety ? &monitor : nullptr);
  core.set_timestamps(!lockstep);  // lockstep: the tick's start and end are its times
  EchoLatency latency;
  SequenceTracker sequence(SequenceTracker::MaxStepFor(o.watchdog_s, o.rate_hz));

  RealtimeScope rt(o.realtime, &sum.warnings);
  SignalScope signals(o.handle_signals);
  stop_.store(false);

  const std::int64_t t0 = MonotonicNs();
  const std::int64_t origin = o.time_origin_ns > 0 ? o.time_origin_ns : t0;
  TickPacer pacer(o.clock, period_ns, n_planned);
  pacer.Begin(t0);
  StopRule stop(o.max_consecutive_protocol_errors,
                static_cast<std::int64_t>(o.watchdog_s * 1e9), t0);
  StopReason reason = StopReason::kCompleted;
  char message[320] = "all deadlines done";
  std::int64_t prev_start = 0;
  std::uint32_t next_flags = 0;  // flags the pacer set for the coming tick
  TickRecord tr;

  while (pacer.More()) {
    if (const int sig = PendingStopSignal(); sig != 0) {
      reason = StopReason::kInterrupted;
      std::snprintf(message, sizeof(message), "interrupted by signal %d", sig);
      break;
    }
    if (stop_.load(std::memory_order_relaxed)) {
      reason = StopReason::kStopRequested;
      std::snprintf(message, sizeof(message), "stop requested");
      break;
    }
    // Pacing.
    std::int64_t start = pacer.Wait(&sum.statistics);
    if (PendingStopSignal() != 0) continue;

    // Gain changes due now (checked against the envelope), then read -> update -> write.
    const std::uint32_t gain_flags = guard_ != nullptr ? guard_->OnTick(pacer.deadline()) : 0;
    const IoStatus status = core.Tick(&tr);
    const std::int64_t end =
        virtual_time ? start : (lockstep ? MonotonicNs() : tr.write_done_ns);

    // Bookkeeping: sequence tracking, latency, statistics.
    const bool fresh = tr.read_status == IoStatus::kOk;
    if (o.clock == ClockSource::kDevice) start = tr.read_done_ns;
    std::uint32_t flags = next_flags | TickFlags(tr) | gain_flags;
    next_flags = 0;
    std::uint64_t tick_index = pacer.deadline();
    const char* sequence_fault = nullptr;
    if (fresh) {
      stop.NoteFresh(lockstep ? end : tr.read_done_ns);
      const SequenceTracker::Step step = sequence.Observe(tr.sample.sequence);
      if (step.fault) {
        sequence_fault = sequence.message();
      } else if (o.clock == ClockSource::kDevice && step.skipped > 0) {
        sum.overruns += step.skipped;
        flags |= kFlagSequenceGap;
      }
      if (o.clock == ClockSource::kDevice) tick_index = step.index;
      if (!lockstep) {  // a lockstep run keeps no latency statistics
        latency.OnSample(tr.sample.echoed_sequence, tr.read_done_ns, &sum.statistics);
        if (tr.write_status == IoStatus::kOk) latency.OnWrite(tr.write_done_ns);
      }
      if (prev_start != 0 && o.clock != ClockSource::kLockstep) {
        sum.statistics.AddPeriod(start - prev_start);
      }
      prev_start = start;
      if (!virtual_time) sum.statistics.AddCompute(end - start);
    } else if (tr.read_status == IoStatus::kTimeout) {
      ++sum.read_timeouts;
    }

    // The log record (or just its columns).
    if (columns_ != nullptr) {
      columns_->Push(tick_index, tr.sample.position_m, tr.force_command_N, flags);
    }
    if (log_ != nullptr || records_ != nullptr) {
      LogRecord r = MakeLogRecord(tr, start - origin, tick_index, flags, end - start);
      if (records_ != nullptr && records_->size() < records_->capacity()) {
        if (!virtual_time) SealRecord(&r);  // virtual-time records are never written
        records_->push_back(r);
      }
      if (log_ != nullptr) log_->Push(r);
    }
    ++sum.ticks;
    if (fresh) {
      ++sum.samples;
      sum.last_force_command_N = tr.force_command_N;
    }

    // The stop decision.
    StopRule::Inputs in;
    in.status = status;
    in.tick = &tr;
    in.sequence_fault = sequence_fault;
    in.log_failed = log_ != nullptr && log_->disk_errors() != 0;
    in.safety_tripped = monitor.tripped();
    in.safety_sample_fault = monitor.sample_fault();
    in.safety_message = monitor.trip_message();
    in.tick_index = tick_index;
    in.now_ns = virtual_time ? end + period_ns : (lockstep ? end : MonotonicNs());
    if (stop.Check(in, &reason)) {
      std::snprintf(message, sizeof(message), "%s", stop.message());
      pacer.Finish(tick_index);
      break;
    }
    pacer.Advance(in.now_ns, fresh, tick_index, &sum.overruns, &sum.late_ticks, &next_flags);
  }
  sum.protocol_errors = stop.protocol_errors();

  device_.SafeStop();
  sum.force_zeroed = true;
  sum.elapsed_s = (MonotonicNs() - t0) * 1e-9;
  sum.deadlines_elapsed = pacer.deadline();
  sum.reason = reason;
  sum.message = message;
  sum.device_diagnostics = device_.Diagnostics();
  // A stop the device caused says what the transport saw (e.g. every report
  // rejected as a duplicate behind a watchdog stop).
  const bool device_stop = reason == StopReason::kWatchdog || reason == StopReason::kDeviceError ||
                           reason == StopReason::kDisconnected;
  if (device_stop && !sum.device_diagnostics.empty()) {
    sum.message += "; device: " + sum.device_diagnostics;
  }
  sum.usable = reason == StopReason::kCompleted || reason == StopReason::kStopRequested ||
               reason == StopReason::kInterrupted;
  sum.saturated_ticks = monitor.saturated_ticks();
  sum.brake_ticks = monitor.brake_ticks();
  if (log_ != nullptr) sum.log_ring_dropped = log_->stats().ring_dropped;
  if (guard_ != nullptr) {
    sum.gain_changes_applied = guard_->changes_applied();
    sum.gain_changes_refused = guard_->changes_refused();
    sum.gains = guard_->SummaryJson();
  }
  return sum;
}

}  // namespace hapticrig
