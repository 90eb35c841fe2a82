#include "hapticrig/transport/rig_device.h"

#include <chrono>
#include <cstdio>
#include <stdexcept>

#include "hapticrig/common/check.h"

namespace hapticrig {
namespace {

// At most one kernel hidraw queue's worth of reports per Read (hidraw keeps
// 64), so a device producing reports faster than they are read cannot hold
// the tick forever; what is left is drained by the next Read.
constexpr int kMaxDrainPerRead = 64;

std::int64_t NowNs() noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

}  // namespace

void RigDeviceOptions::Validate(const char* kind) const {
  if (read_timeout_ms < 0 || read_timeout_ms > 1000) {
    ThrowInvalid(kind, ": read timeout must be in [0, 1000] ms, got ", read_timeout_ms, " ms");
  }
  if (watchdog_timeout_ms < HR_WATCHDOG_MS_MIN || watchdog_timeout_ms > HR_WATCHDOG_MS_MAX) {
    ThrowInvalid(kind, ": watchdog timeout must be in [", HR_WATCHDOG_MS_MIN, ", ",
                 HR_WATCHDOG_MS_MAX, "] ms, got ", watchdog_timeout_ms, " ms");
  }
}

RigDevice::RigDevice(std::unique_ptr<ReportTransport> transport, RigDeviceOptions options)
    : transport_(std::move(transport)), options_(options) {
  if (!transport_) ThrowInvalid("rig device: no report transport given");
  options_.Validate(transport_->kind());
  uri_ = transport_->uri();
}

RigDevice::~RigDevice() {
  if (transport_ && transport_->is_open()) {
    enable_ = false;
    SendCommand(0.0, false, 50);  // zero force, disabled, and out before the link closes
    transport_->Close();
  }
}

void RigDevice::DoConfigure() {
  std::uint8_t buf[HR_REPORT_SIZE + 1] = {};
  const std::size_t n = transport_->Open(buf, sizeof buf);
  hr_description_report d;
  const hr_reason r = hr_decode_description(buf, n, &d);
  if (r != HR_OK) {
    transport_->Close();
    throw std::runtime_error(std::string(transport_->kind()) + ": " + transport_->uri() +
                             ": " + transport_->description_source() + " rejected (" +
                             hr_reason_name(r) + ", " +
                             std::to_string(n) + " bytes); is this firmware speaking protocol "
                             "version " + std::to_string(HR_PROTOCOL_VERSION) + "?");
  }
  transport_->LearnSerial(d.serial);
  uri_ = transport_->uri();
  link_ = std::make_unique<RigLink>(d, options_.watchdog_timeout_ms);
}

void RigDevice::DoActivate() { enable_ = true; }

void RigDevice::DoDeactivate() {
  enable_ = false;
  SendCommand(0.0, false, 0);
}

void RigDevice::DoShutdown() {
  enable_ = false;
  // Best effort: a zero-force, disabled command that has left before the link closes.
  if (transport_->is_open() && link_ && !disconnected_) SendCommand(0.0, false, 50);
  transport_->Close();
}

IoStatus RigDevice::Fail(IoStatus status, const char* what) noexcept {
  std::snprintf(last_error_.data(), last_error_.size(), "%s %s: %s", uri_.c_str(),
                status == IoStatus::kDisconnected ? "disconnected" : ToString(status), what);
  if (status == IoStatus::kDisconnected) disconnected_ = true;
  return status;
}

IoStatus RigDevice::TransportFailed(const char* what) noexcept {
  const IoStatus status = transport_->error_status();
  const char* why = transport_->error_text();
  std::snprintf(last_error_.data(), last_error_.size(), "%s %s: %s%s%s", uri_.c_str(),
                status == IoStatus::kDisconnected ? "disconnected" : ToString(status), what,
                why[0] != '\0' ? ": " : "", why);
  if (status == IoStatus::kDisconnected) disconnected_ = true;
  return status;
}

IoStatus RigDevice::DoRead(DeviceSample* out) noexcept {
  if (disconnected_ || link_ == nullptr) return IoStatus::kDisconnected;
  std::uint8_t buf[HR_REPORT_SIZE + 1];  // +1: an oversize report stays detectable
  bool malformed = false;
  auto consume = [&](int n) {
    const hr_reason r = link_->OnReport(buf, static_cast<std::size_t>(n), NowNs(), &newest_);
    if (r != HR_OK && r != HR_ERR_DUPLICATE && r != HR_ERR_OUT_OF_ORDER) malformed = true;
  };
  auto drain = [&]() -> bool {
    for (int i = 0; i < kMaxDrainPerRead; ++i) {
      const int n = transport_->ReadReport(buf, sizeof buf, 0);
      if (n < 0) return false;
      if (n == 0) return true;
      consume(n);
    }
    return true;
  };
  if (!drain()) return TransportFailed("read failed");
  if (link_->pending() == 0) {
    const int n = transport_->ReadReport(buf, sizeof buf, options_.read_timeout_ms);
    if (n < 0) return TransportFailed("read failed");
    if (n > 0) {
      consume(n);
      if (!drain()) return TransportFailed("read failed");
    }
  }
  if (link_->pending() == 0) {
    if (malformed) return Fail(IoStatus::kProtocolError, "only malformed reports arrived");
    link_->CountTimeout();
    return IoStatus::kTimeout;
  }
  link_->MarkUsed();
  *out = newest_;
  const bool estop = (newest_.status_flags & HR_STATUS_EMERGENCY_STOP) != 0;
  const bool tripped = enable_ && (newest_.status_flags & HR_STATUS_WATCHDOG_TRIPPED) != 0;
  if (estop || tripped) {
    return Fail(IoStatus::kFault, estop ? "emergency stop is active"
                                        : "device watchdog tripped (commands arrived too late)");
  }
  return IoStatus::kOk;
}

IoStatus RigDevice::SendCommand(double force_N, bool enable, int wait_ms) noexcept {
  if (disconnected_ || link_ == nullptr || !transport_->is_open()) return IoStatus::kDisconnected;
  std::uint8_t buf[HR_REPORT_SIZE];
  link_->MakeCommand(force_N, enable, NowNs(), buf);
  const int n = transport_->WriteReport(buf, sizeof buf, wait_ms);
  link_->OnCommandSent(n == static_cast<int>(sizeof buf));
  if (n < 0) return TransportFailed("write failed");
  if (n != static_cast<int>(sizeof buf)) return Fail(IoStatus::kProtocolError, "short write");
  return IoStatus::kOk;
}

IoStatus RigDevice::DoWrite(double force_N) noexcept { return SendCommand(force_N, enable_, 0); }

std::string RigDevice::Diagnostics() const {
  return FormatDiagnostics(last_error_.data(), link_.get());
}

DeviceInfo RigDevice::Info() const {
  DeviceInfo info;
  info.uri = uri_;
  info.kind = transport_->kind();
  info.name = transport_->name();
  if (link_) FillInfoFromDescription(link_->description(), &info);
  return info;
}

}  // namespace hapticrig
