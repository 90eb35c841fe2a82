#include "hapticrig/loop/loop_parts.h"

#include <time.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace hapticrig {

namespace detail {
std::atomic<int> g_stop_signal{0};
}  // namespace detail

namespace {
using detail::g_stop_signal;
extern "C" void OnStopSignal(int sig) { g_stop_signal.store(sig, std::memory_order_relaxed); }

void SleepUntil(std::int64_t deadline_ns) noexcept {
  timespec ts;
  ts.tv_sec = deadline_ns / 1'000'000'000;
  ts.tv_nsec = deadline_ns % 1'000'000'000;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    if (g_stop_signal.load(std::memory_order_relaxed) != 0) return;
  }
}
}  // namespace

SignalScope::SignalScope(bool on) : on_(on) {
  if (!on_) return;
  g_stop_signal.store(0);
  struct sigaction sa;
  std::memset(&sa, 0, sizeof(sa));
  sa.sa_handler = OnStopSignal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, &old_int_);
  sigaction(SIGTERM, &sa, &old_term_);
}

SignalScope::~SignalScope() {
  if (!on_) return;
  sigaction(SIGINT, &old_int_, nullptr);
  sigaction(SIGTERM, &old_term_, nullptr);
}

std::int64_t TickPacer::WaitPaced(LoopStatistics* stats) noexcept {
  if (clock_ != ClockSource::kHost) return MonotonicNs();
  next_ += period_ns_;
  SleepUntil(next_);
  const std::int64_t start = MonotonicNs();
  if (PendingStopSignal() == 0) stats->AddWakeLate(start - next_);
  return start;
}

void TickPacer::AdvancePaced(std::int64_t now_ns, bool fresh, std::uint64_t tick_index,
                        std::uint64_t* overruns, std::uint64_t* late_ticks,
                        std::uint32_t* next_flags) noexcept {
  switch (clock_) {
    case ClockSource::kHost: {
      ++k_;
      if (now_ns >= next_ + period_ns_) {
        // Overran: skip the deadlines already past; they get no tick.
        const std::int64_t missed = (now_ns - next_) / period_ns_;
        const std::uint64_t left = n_ - k_;
        const std::uint64_t skip =
            static_cast<std::uint64_t>(missed) < left ? static_cast<std::uint64_t>(missed) : left;
        *overruns += skip;
        ++*late_ticks;
        next_ += static_cast<std::int64_t>(skip) * period_ns_;
        k_ += skip;
        *next_flags |= kFlagLate;
      }
      break;
    }
    case ClockSource::kDevice:
      if (fresh) k_ = tick_index + 1;
      break;
    case ClockSource::kLockstep:  // inline in Advance
      break;
  }
}

std::uint32_t SequenceTracker::MaxStepFor(double watchdog_s, double rate_hz) noexcept {
  const double jump_limit = watchdog_s * rate_hz;
  if (jump_limit < 2.0) return 2u;
  if (jump_limit > 1e9) return 1000000000u;
  return static_cast<std::uint32_t>(jump_limit);
}

SequenceTracker::Step SequenceTracker::ObserveFirstOrFault(std::uint32_t seq) noexcept {
  Step s;
  if (!have_) {
    have_ = true;
    first_ = prev_ = seq;
    return s;
  }
  const std::uint32_t step = seq - prev_;  // unsigned: wraps correctly
  if (step == 0 || step > max_step_) {
    std::snprintf(message_, sizeof(message_),
                  "device report sequence %s: %u after %u (at most %u reports may be "
                  "lost); force set to zero",
                  step == 0 ? "repeated" : (step > 0x80000000u ? "went back" : "jumped"), seq,
                  prev_, max_step_);
    s.fault = true;
  } else {
    s.skipped = step - 1;
  }
  s.index = seq - first_;
  prev_ = seq;
  return s;
}

void EchoLatency::OnSample(std::uint32_t echo, std::int64_t fresh_at_ns,
                           LoopStatistics* stats) noexcept {
  if (echo != last_echo_ && echo != 0 && echo <= written_ && written_ - echo < kSlots) {
    stats->AddLatency(fresh_at_ns - written_at_ns_[echo % kSlots]);
  }
  last_echo_ = echo;
}

void EchoLatency::OnWrite(std::int64_t written_ns) noexcept {
  ++written_;
  written_at_ns_[written_ % kSlots] = written_ns;
}

LogRecord MakeLogRecord(const TickRecord& tr, std::int64_t host_time_ns, std::uint64_t tick,
                        std::uint32_t flags, std::int64_t compute_ns) noexcept {
  LogRecord r;
  r.host_time_ns = host_time_ns;
  r.device_time_us = tr.sample.device_time_us;
  r.tick = tick;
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
  const std::int64_t c = compute_ns;
  r.compute_ns = static_cast<std::uint32_t>(c < 0 ? 0 : (c > 0xFFFFFFFFLL ? 0xFFFFFFFFLL : c));
  return r;
}

bool StopRule::CheckEach(const Inputs& in, StopReason* reason) noexcept {
  const TickRecord& tr = *in.tick;
  const bool sequence_fault = in.sequence_fault != nullptr && in.sequence_fault[0] != '\0';
  if (sequence_fault) {
    *reason = StopReason::kDeviceError;
    std::snprintf(message_, sizeof(message_), "%s", in.sequence_fault);
    return true;
  }
  if (in.log_failed) {
    *reason = StopReason::kLogFailed;
    std::snprintf(message_, sizeof(message_),
                  "log: a write failed (disk full or I/O error) by tick %llu; the log holds "
                  "every tick it could write; force set to zero",
                  (unsigned long long)in.tick_index);
    return true;
  }
  if (in.safety_tripped) {
    *reason = in.safety_sample_fault ? StopReason::kDeviceError : StopReason::kInstability;
    std::snprintf(message_, sizeof(message_), "%s", in.safety_message);
    return true;
  }
  const bool tolerated = in.status == IoStatus::kProtocolError &&
                         tr.read_status == IoStatus::kProtocolError &&
                         ++protocol_streak_ <= max_protocol_streak_;
  if (tr.read_status == IoStatus::kProtocolError) ++protocol_errors_;
  if (tr.read_status == IoStatus::kOk) protocol_streak_ = 0;
  if (in.status != IoStatus::kOk && in.status != IoStatus::kTimeout && !tolerated) {
    *reason = in.status == IoStatus::kDisconnected ? StopReason::kDisconnected
                                                   : StopReason::kDeviceError;
    const bool on_read = tr.read_status != IoStatus::kOk;
    std::snprintf(message_, sizeof(message_), "device %s on %s at tick %llu",
                  ToString(in.status), on_read ? "read" : "write",
                  (unsigned long long)in.tick_index);
    return true;
  }
  if (in.now_ns - last_fresh_ns_ > watchdog_ns_) {
    *reason = StopReason::kWatchdog;
    std::snprintf(message_, sizeof(message_),
                  "watchdog: no fresh device sample for %.1f ms (limit %.1f ms)",
                  (in.now_ns - last_fresh_ns_) * 1e-6, watchdog_ns_ * 1e-6);
    return true;
  }
  return false;
}

}  // namespace hapticrig
