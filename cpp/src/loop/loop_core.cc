#include "hapticrig/loop/loop_core.h"

#include <time.h>

namespace hapticrig {

std::int64_t MonotonicNs() noexcept {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

IoStatus LoopCore::Tick(TickRecord* out) noexcept {
  out->tick = tick_;
  out->filter_flags = 0;
  out->read_status = device_.Read(&out->sample);
  if (timestamps_) out->read_done_ns = MonotonicNs();
  if (out->read_status == IoStatus::kTimeout) {
    out->write_status = IoStatus::kTimeout;
    if (timestamps_) out->write_done_ns = out->read_done_ns;
    return IoStatus::kTimeout;
  }
  if (out->read_status != IoStatus::kOk) {
    device_.SafeStop();
    out->force_law_N = 0.0;
    out->force_command_N = 0.0;
    out->write_status = out->read_status;
    if (timestamps_) out->write_done_ns = MonotonicNs();
    return out->read_status;
  }
  out->force_law_N = law_.Update(out->sample.position_m);
  out->velocity_estimate_m_s = law_.velocity_estimate_m_s();
  out->force_command_N =
      filter_ ? filter_->Filter(out->sample, out->force_law_N, &out->filter_flags)
              : out->force_law_N;
  out->write_status = device_.Write(out->force_command_N);
  if (timestamps_) out->write_done_ns = MonotonicNs();
  ++tick_;
  return out->write_status;
}

}  // namespace hapticrig
