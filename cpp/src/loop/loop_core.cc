#include "hapticrig/loop/loop_core.h"

namespace hapticrig {

IoStatus LoopCore::Tick(TickRecord* out) noexcept {
  out->tick = tick_;
  out->read_status = device_.Read(&out->sample);
  if (out->read_status == IoStatus::kTimeout) {
    out->write_status = IoStatus::kTimeout;
    return IoStatus::kTimeout;
  }
  if (out->read_status != IoStatus::kOk) {
    device_.SafeStop();
    out->force_command_N = 0.0;
    out->write_status = out->read_status;
    return out->read_status;
  }
  out->force_command_N = law_.Update(out->sample.position_m);
  out->velocity_estimate_m_s = law_.velocity_estimate_m_s();
  out->write_status = device_.Write(out->force_command_N);
  ++tick_;
  return out->write_status;
}

}  // namespace hapticrig
