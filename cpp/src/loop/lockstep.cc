#include "hapticrig/loop/lockstep.h"

#include <cmath>
#include <limits>
#include <sstream>

#include "hapticrig/common/check.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {

void LockstepRecord::Resize(std::size_t n) {
  for (auto* v : {&t_s, &x_m, &v_m_s, &x_hat_m, &v_hat_m_s, &F_a_N, &F_h_N}) v->resize(n);
  counts.resize(n);
}

std::string LockstepSummary::BriefReport() const {
  std::ostringstream os;
  os << "lockstep: " << ticks_run << " ticks " << (ok ? "ok" : "stopped: " + message);
  return os.str();
}

LockstepSummary RunLockstep(Device& device, ControlLaw& law, const LockstepOptions& options,
                            LockstepRecord* record) {
  if (record == nullptr) ThrowInvalid("RunLockstep: record must not be null");
  if (options.num_ticks < 1) ThrowInvalid("RunLockstep: num_ticks must be >= 1, got 0");
  if (device.state() != LifecycleState::kActive) {
    ThrowInvalid("RunLockstep: the device must be active, it is ", ToString(device.state()),
                 " (call Configure() and Activate() first)");
  }
  const std::size_t n = options.num_ticks;
  record->Resize(n);
  const auto* sim = dynamic_cast<const SimDevice*>(&device);
  const Plant* plant = sim ? &sim->plant() : nullptr;
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

  LoopCore core(device, law);
  TickRecord tick;
  LockstepSummary summary;
  std::size_t i = 0;
  for (; i < n; ++i) {
    const IoStatus status = core.Tick(&tick);
    record->t_s[i] = plant ? plant->time_s() : 1e-6 * static_cast<double>(tick.sample.device_time_us);
    record->x_m[i] = plant ? plant->position_m() : kNaN;
    record->v_m_s[i] = plant ? plant->velocity_m_s() : kNaN;
    record->x_hat_m[i] = tick.sample.position_m;
    record->counts[i] = tick.sample.encoder_counts;
    record->v_hat_m_s[i] = tick.velocity_estimate_m_s;
    record->F_a_N[i] = plant ? plant->command_N() : tick.force_command_N;
    record->F_h_N[i] = plant ? plant->human_force_N() : kNaN;
    summary.status = status;
    if (status != IoStatus::kOk) break;
  }
  summary.ticks_run = i < n ? i + 1 : n;
  summary.ok = i == n;
  if (!summary.ok) {
    std::ostringstream os;
    os.precision(9);
    os << "tick " << i << " (t = " << record->t_s[i] << " s): ";
    if (tick.read_status != IoStatus::kOk) {
      os << "read failed (" << ToString(tick.read_status) << ")";
    } else if (tick.write_status == IoStatus::kInvalidCommand) {
      os << "the control law returned a non-finite force (" << tick.force_command_N
         << " N) for x_hat = " << tick.sample.position_m << " m; the device was sent zero force";
    } else {
      os << "write failed (" << ToString(tick.write_status) << ", force " << tick.force_command_N
         << " N)";
    }
    summary.message = os.str();
  }
  record->Resize(summary.ticks_run);
  return summary;
}

}  // namespace hapticrig
