#include "hapticrig/device/device.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace hapticrig {

nlohmann::json ToJson(const DeviceInfo& i) {
  return {{"uri", i.uri},
          {"kind", i.kind},
          {"name", i.name},
          {"serial", i.serial},
          {"firmware_version", i.firmware_version},
          {"delta_m", i.delta_m},
          {"counts_per_m", i.counts_per_m},
          {"max_force_N", i.max_force_N},
          {"force_resolution_N", i.force_resolution_N},
          {"period_s", i.period_s}};
}

const char* ToString(IoStatus status) noexcept {
  switch (status) {
    case IoStatus::kOk: return "ok";
    case IoStatus::kTimeout: return "timeout";
    case IoStatus::kRefused: return "refused";
    case IoStatus::kDisconnected: return "disconnected";
    case IoStatus::kProtocolError: return "protocol error";
    case IoStatus::kFault: return "device fault";
    case IoStatus::kInvalidCommand: return "invalid command";
  }
  return "unknown";
}

const char* ToString(LifecycleState state) noexcept {
  switch (state) {
    case LifecycleState::kUnconfigured: return "unconfigured";
    case LifecycleState::kInactive: return "inactive";
    case LifecycleState::kActive: return "active";
    case LifecycleState::kFinalized: return "finalized";
  }
  return "unknown";
}

namespace {
[[noreturn]] void BadTransition(const char* op, LifecycleState from) {
  throw std::runtime_error(std::string("device: cannot ") + op + " from state '" +
                           ToString(from) + "'");
}
}  // namespace

void Device::Configure() {
  if (state_ != LifecycleState::kUnconfigured) BadTransition("configure", state_);
  DoConfigure();
  state_ = LifecycleState::kInactive;
}

void Device::Activate() {
  if (state_ != LifecycleState::kInactive) BadTransition("activate", state_);
  DoActivate();
  state_ = LifecycleState::kActive;
}

void Device::Deactivate() {
  if (state_ != LifecycleState::kActive) BadTransition("deactivate", state_);
  DoWrite(0.0);
  DoDeactivate();
  state_ = LifecycleState::kInactive;
}

void Device::Shutdown() {
  if (state_ == LifecycleState::kFinalized) return;
  if (state_ != LifecycleState::kUnconfigured) {
    SafeStop();
    DoShutdown();
  }
  state_ = LifecycleState::kFinalized;
}

IoStatus Device::Read(DeviceSample* out) noexcept {
  if (state_ != LifecycleState::kInactive && state_ != LifecycleState::kActive) {
    return IoStatus::kRefused;
  }
  return DoRead(out);
}

IoStatus Device::Write(double force_N) noexcept {
  if (state_ != LifecycleState::kActive) return IoStatus::kRefused;
  if (!std::isfinite(force_N)) {
    DoWrite(0.0);
    return IoStatus::kInvalidCommand;
  }
  return DoWrite(force_N);
}

void Device::SafeStop() noexcept {
  if (state_ == LifecycleState::kInactive || state_ == LifecycleState::kActive) DoWrite(0.0);
}

}  // namespace hapticrig
