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
}

namespace {

std::atomic<int> g_signal{0};
extern "C" void OnStopSignal(int sig) { g_signal.store(sig, std::memory_order_relaxed); }

// Installs SIGINT/SIGTERM handlers for the run; restores the previous ones.
class SignalScope {
 public:
  explicit SignalScope(bool on) : on_(on) {
    if (!on_) return;
    g_signal.store(0);
    struct sigaction sa;
    std::memset(&sa, 0, sizeof(sa));
    sa.sa_handler = OnStopSignal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int_);
    sigaction(SIGTERM, &sa, &old_term_);
  }
  ~SignalScope() {
    if (!on_) return;
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  bool on_;
  struct sigaction old_int_{};
  struct sigaction old_term_{};
};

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

void SleepUntil(std::int64_t deadline_ns) noexcept {
  timespec ts;
  ts.tv_sec = deadline_ns / 1'000'000'000;
  ts.tv_nsec = deadline_ns % 1'000'000'000;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    if (g_signal.load(std::memory_order_relaxed) != 0) return;
  }
}

StopReason ReasonFor(IoStatus s) noexcept {
  return s == IoStatus::kDisconnected ? StopReason::kDisconnected : StopReason::kDeviceError;
}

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
}

LoopSummary RealtimeLoop::Run() {
  const LoopOptions& o = options_;
  const std::int64_t period_ns = static_cast<std::int64_t>(std::llround(1e9 / o.rate_hz));
  const std::uint64_t n_planned =
      static_cast<std::uint64_t>(std::llround(o.duration_s * o.rate_hz));
  const std::int64_t watchdog_ns = static_cast<std::int64_t>(o.watchdog_s * 1e9);

  LoopSummary sum;
  sum.statistics = LoopStatistics(period_ns);
  sum.deadlines_planned = n_planned;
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
  core.set_timestamps(true);

  // Round-trip latency: host time at which command number c (1, 2, ...) was
  // written, kept for the last 1024 commands.
  constexpr std::uint32_t kEchoSlots = 1024;
  std::vector<std::int64_t> write_time_ns(kEchoSlots, 0);
  std::uint32_t commands_written = 0;
  std::uint32_t last_echo = 0;

  RealtimeScope rt(o.realtime, &sum.warnings);
  SignalScope signals(o.handle_signals);
  stop_.store(false);

  const std::int64_t t0 = MonotonicNs();
  const std::int64_t origin = o.time_origin_ns > 0 ? o.time_origin_ns : t0;
  std::int64_t next = t0;
  std::int64_t prev_start = 0;
  std::int64_t last_fresh = t0;
  std::uint64_t k = 0;  // deadline / report index
  bool have_seq = false;
  std::uint32_t seq0 = 0, prev_seq = 0;
  std::uint32_t pending_flags = 0;
  int protocol_streak = 0;
  // More reports missing than the watchdog allows is a fault, not lost reports.
  const double jump_limit = o.watchdog_s * o.rate_hz;
  const std::uint32_t max_sequence_step =
      jump_limit < 2.0 ? 2u : (jump_limit > 1e9 ? 1000000000u : static_cast<std::uint32_t>(jump_limit));
  char sequence_fault[160] = "";
  StopReason reason = StopReason::kCompleted;
  char message[320] = "all deadlines done";
  TickRecord tr;

  while (k < n_planned) {
    if (g_signal.load(std::memory_order_relaxed) != 0) {
      reason = StopReason::kInterrupted;
      std::snprintf(message, sizeof(message), "interrupted by signal %d",
                    g_signal.load(std::memory_order_relaxed));
      break;
    }
    if (stop_.load(std::memory_order_relaxed)) {
      reason = StopReason::kStopRequested;
      std::snprintf(message, sizeof(message), "stop requested");
      break;
    }
    std::int64_t start = 0;
    if (o.clock == ClockSource::kHost) {
      next += period_ns;
      SleepUntil(next);
      if (g_signal.load(std::memory_order_relaxed) != 0) continue;
      start = MonotonicNs();
      sum.statistics.AddWakeLate(start - next);
    } else {
      start = MonotonicNs();
    }

    const IoStatus st = core.Tick(&tr);
    const std::int64_t fresh_at = tr.read_done_ns;
    if (o.clock == ClockSource::kDevice) start = tr.read_done_ns;

    std::uint32_t flags = pending_flags | tr.filter_flags;
    pending_flags = 0;
    std::uint64_t tick_index = k;
    if (tr.read_status == IoStatus::kOk) {
      last_fresh = fresh_at;
      const std::uint32_t seq = tr.sample.sequence;
      if (!have_seq) {
        have_seq = true;
        seq0 = seq;
      } else if (seq == prev_seq || seq - prev_seq > max_sequence_step) {
        std::snprintf(sequence_fault, sizeof(sequence_fault),
                      "device report sequence %s: %u after %u (at most %u reports may be "
                      "lost); force set to zero",
                      seq == prev_seq ? "repeated"
                                      : (seq - prev_seq > 0x80000000u ? "went back" : "jumped"),
                      seq, prev_seq, max_sequence_step);
      } else if (o.clock == ClockSource::kDevice) {
        const std::uint32_t gap = seq - prev_seq;  // unsigned: wraps correctly
        if (gap > 1) {
          sum.overruns += gap - 1;
          flags |= kFlagSequenceGap;
        }
      }
      if (o.clock == ClockSource::kDevice) tick_index = seq - seq0;
      prev_seq = seq;
      // Echo latency: the device has now seen command `echo`.
      const std::uint32_t echo = tr.sample.echoed_sequence;
      if (echo != last_echo && echo != 0 && echo <= commands_written &&
          commands_written - echo < kEchoSlots) {
        sum.statistics.AddLatency(fresh_at - write_time_ns[echo % kEchoSlots]);
      }
      last_echo = echo;
      if (tr.write_status == IoStatus::kOk) {
        ++commands_written;
        write_time_ns[commands_written % kEchoSlots] = tr.write_done_ns;
      }
    } else if (tr.read_status == IoStatus::kTimeout) {
      ++sum.read_timeouts;
      flags |= kFlagReadTimeout;
    } else {
      flags |= kFlagReadError;
    }
    if (tr.write_status != IoStatus::kOk && tr.write_status != IoStatus::kTimeout) {
      flags |= kFlagWriteError;
    }

    // Statistics of a tick that read a sample.
    if (tr.read_status == IoStatus::kOk) {
      if (prev_start != 0 && o.clock != ClockSource::kLockstep) {
        sum.statistics.AddPeriod(start - prev_start);
      }
      prev_start = start;
      sum.statistics.AddCompute(tr.write_done_ns - start);
    }

    if (log_ != nullptr || records_ != nullptr) {
      LogRecord r;
      r.host_time_ns = start - origin;
      r.device_time_us = tr.sample.device_time_us;
      r.tick = tick_index;
      r.encoder_counts = tr.sample.encoder_counts;
      r.x_hat_m = tr.sample.position_m;
      r.velocity_m_s = tr.velocity_estimate_m_s;
      r.force_law_N = tr.force_law_N;
      r.force_command_N = tr.force_command_N;
      r.measured_force_N = tr.sample.measured_force_N;
      r.sequence = tr.sample.sequence;
      r.echoed_sequence = tr.sample.echoed_sequence;
      r.device_status = tr.sample.status_flags;
      r.flags = flags;
      const std::int64_t c = tr.write_done_ns - start;
      r.compute_ns = static_cast<std::uint32_t>(c < 0 ? 0 : (c > 0xFFFFFFFFLL ? 0xFFFFFFFFLL : c));
      if (records_ != nullptr && records_->size() < records_->capacity()) {
        SealRecord(&r);
        records_->push_back(r);
      }
      if (log_ != nullptr) log_->Push(r);
    }
    ++sum.ticks;
    if (tr.read_status == IoStatus::kOk) {
      ++sum.samples;
      sum.last_force_command_N = tr.force_command_N;
    }

    // Ways out.
    if (sequence_fault[0] != '\0' || (log_ != nullptr && log_->disk_errors() != 0)) {
      const bool log_failed = sequence_fault[0] == '\0';
      reason = log_failed ? StopReason::kLogFailed : StopReason::kDeviceError;
      if (log_failed) {
        std::snprintf(message, sizeof(message),
                      "log: a write failed (disk full or I/O error) by tick %llu; the log holds "
                      "every tick it could write; force set to zero",
                      (unsigned long long)tick_index);
      } else {
        std::snprintf(message, sizeof(message), "%s", sequence_fault);
      }
      k = (o.clock == ClockSource::kDevice) ? tick_index + 1 : k + 1;
      break;
    }
    if (monitor.tripped()) {
      reason = monitor.sample_fault() ? StopReason::kDeviceError : StopReason::kInstability;
      std::snprintf(message, sizeof(message), "%s", monitor.trip_message());
      k = (o.clock == ClockSource::kDevice) ? tick_index + 1 : k + 1;
      break;
    }
    const bool tolerated =
        st == IoStatus::kProtocolError && tr.read_status == IoStatus::kProtocolError &&
        ++protocol_streak <= o.max_consecutive_protocol_errors;
    if (tr.read_status == IoStatus::kProtocolError) ++sum.protocol_errors;
    if (tr.read_status == IoStatus::kOk) protocol_streak = 0;
    if (st != IoStatus::kOk && st != IoStatus::kTimeout && !tolerated) {
      reason = ReasonFor(st);
      const bool on_read = tr.read_status != IoStatus::kOk;
      std::snprintf(message, sizeof(message), "device %s on %s at tick %llu", ToString(st),
                    on_read ? "read" : "write", (unsigned long long)tick_index);
      k = (o.clock == ClockSource::kDevice) ? tick_index + 1 : k + 1;
      break;
    }
    const std::int64_t now = MonotonicNs();
    if (now - last_fresh > watchdog_ns) {
      reason = StopReason::kWatchdog;
      std::snprintf(message, sizeof(message),
                    "watchdog: no fresh device sample for %.1f ms (limit %.1f ms)",
                    (now - last_fresh) * 1e-6, watchdog_ns * 1e-6);
      k = (o.clock == ClockSource::kDevice) ? tick_index + 1 : k + 1;
      break;
    }

    if (o.clock == ClockSource::kHost) {
      ++k;
      if (now >= next + period_ns) {
        // Overran: skip the deadlines already past; they get no tick.
        const std::int64_t missed = (now - next) / period_ns;
        const std::uint64_t left = n_planned - k;
        const std::uint64_t skip =
            static_cast<std::uint64_t>(missed) < left ? static_cast<std::uint64_t>(missed) : left;
        sum.overruns += skip;
        ++sum.late_ticks;
        next += static_cast<std::int64_t>(skip) * period_ns;
        k += skip;
        pending_flags |= kFlagLate;
      }
    } else if (o.clock == ClockSource::kDevice) {
      if (tr.read_status == IoStatus::kOk) k = tick_index + 1;
    } else {
      ++k;
    }
  }

  device_.SafeStop();
  sum.force_zeroed = true;
  sum.elapsed_s = (MonotonicNs() - t0) * 1e-9;
  sum.deadlines_elapsed = k;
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
  return sum;
}

}  // namespace hapticrig
