#include "hapticrig/device/device.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace hapticrig {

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
