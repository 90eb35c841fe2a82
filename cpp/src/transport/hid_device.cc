#include "hapticrig/transport/hid_device.h"

#include <hidapi/hidapi.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <cwchar>
#include <stdexcept>

#include "hapticrig/common/check.h"

namespace hapticrig {
namespace {

constexpr int kMaxDrainPerRead = 64;

std::int64_t NowNs() noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::string Narrow(const wchar_t* w) {
  if (w == nullptr) return "";
  std::string out;
  for (; *w != L'\0'; ++w) out += (*w >= 0x20 && *w < 0x7F) ? static_cast<char>(*w) : '?';
  return out;
}

void EnsureHidInit() {
  if (hid_init() != 0) {
    throw std::runtime_error("hid: hidapi could not be initialised: " + Narrow(hid_error(nullptr)));
  }
}

}  // namespace

std::vector<HidRigEntry> EnumerateHidRigs(std::uint16_t vendor_id, std::uint16_t product_id) {
  EnsureHidInit();
  std::vector<HidRigEntry> rigs;
  hid_device_info* list = hid_enumerate(vendor_id, product_id);
  for (hid_device_info* d = list; d != nullptr; d = d->next) {
    HidRigEntry e;
    e.path = d->path ? d->path : "";
    e.vendor_id = d->vendor_id;
    e.product_id = d->product_id;
    e.serial = Narrow(d->serial_number);
    e.manufacturer = Narrow(d->manufacturer_string);
    e.product = Narrow(d->product_string);
    RigSelector s{"hid", d->vendor_id, d->product_id, e.serial};
    e.uri = FormatRigUri(s);
    rigs.push_back(std::move(e));
  }
  hid_free_enumeration(list);
  return rigs;
}

HidDevice::HidDevice(const std::string& uri, HidDeviceOptions options)
    : HidDevice(ParseRigUri(uri, "hid", HR_USB_PID_HID), "", options) {}

HidDevice::HidDevice(RigSelector selector, std::string path, HidDeviceOptions options)
    : selector_(std::move(selector)), path_(std::move(path)), options_(options) {
  if (options_.read_timeout_ms < 0 || options_.read_timeout_ms > 1000) {
    ThrowInvalid("hid: read timeout must be in [0, 1000] ms, got ", options_.read_timeout_ms,
                 " ms");
  }
  if (options_.watchdog_timeout_ms < HR_WATCHDOG_MS_MIN ||
      options_.watchdog_timeout_ms > HR_WATCHDOG_MS_MAX) {
    ThrowInvalid("hid: watchdog timeout must be in [", HR_WATCHDOG_MS_MIN, ", ",
                 HR_WATCHDOG_MS_MAX, "] ms, got ", options_.watchdog_timeout_ms, " ms");
  }
  uri_ = FormatRigUri(selector_);
}

std::unique_ptr<HidDevice> HidDevice::FromPath(const std::string& path, HidDeviceOptions options) {
  if (path.empty()) ThrowInvalid("hid: device path must not be empty (e.g. /dev/hidraw0)");
  RigSelector s{"hid", HR_USB_VID, HR_USB_PID_HID, ""};
  return std::unique_ptr<HidDevice>(new HidDevice(std::move(s), path, options));
}

HidDevice::~HidDevice() {
  if (handle_ != nullptr) {
    SafeStop();
    Close();
  }
}

void HidDevice::Close() noexcept {
  if (handle_ != nullptr) hid_close(handle_);
  handle_ = nullptr;
}

void HidDevice::DoConfigure() {
  EnsureHidInit();
  if (path_.empty()) {
    const auto rigs = EnumerateHidRigs(selector_.vendor_id, selector_.product_id);
    std::vector<HidRigEntry> matching;
    for (const auto& r : rigs) {
      if (selector_.serial.empty() || r.serial == selector_.serial) matching.push_back(r);
    }
    if (matching.empty()) {
      std::string seen;
      for (const auto& r : rigs) seen += " " + r.uri;
      throw std::runtime_error("hid: no rig " + uri_ + " is attached" +
                               (seen.empty() ? std::string(" (no rig with this VID:PID at all)")
                                             : " (attached:" + seen + ")") +
                               "; `hapticrig devices` lists attached rigs");
    }
    if (matching.size() > 1) {
      std::string seen;
      for (const auto& r : matching) seen += " " + r.uri;
      throw std::runtime_error("hid: " + std::to_string(matching.size()) + " rigs match " + uri_ +
                               ":" + seen + "; add /SERIAL to the URI to choose one");
    }
    path_ = matching.front().path;
    uri_ = matching.front().uri;
  }
  handle_ = hid_open_path(path_.c_str());
  if (handle_ == nullptr) {
    throw std::runtime_error("hid: cannot open " + path_ + " (" + uri_ + "): " +
                             Narrow(hid_error(nullptr)) +
                             "; if this is a permission error, install rig/udev/70-hapticrig.rules "
                             "and join the plugdev group (README, 'udev rule')");
  }
  std::uint8_t buf[HR_REPORT_SIZE + 1] = {};
  buf[0] = HR_REPORT_ID_DESCRIPTION;
  const int n = hid_get_feature_report(handle_, buf, HR_REPORT_SIZE);
  if (n < 0) {
    const std::string why = Narrow(hid_error(handle_));
    Close();
    throw std::runtime_error("hid: " + path_ + ": cannot read the description feature report: " +
                             why);
  }
  hr_description_report d;
  const hr_reason r = hr_decode_description(buf, static_cast<std::size_t>(n), &d);
  if (r != HR_OK) {
    Close();
    throw std::runtime_error("hid: " + path_ + ": description feature report rejected (" +
                             std::string(hr_reason_name(r)) + ", " + std::to_string(n) +
                             " bytes); is this firmware speaking protocol version " +
                             std::to_string(HR_PROTOCOL_VERSION) + "?");
  }
  if (selector_.serial.empty()) {
    selector_.serial = d.serial;
    uri_ = FormatRigUri(selector_);
  }
  link_ = std::make_unique<RigLink>(d, options_.watchdog_timeout_ms);
  // Discard what queued up before we were listening; it is not part of the session.
  std::uint8_t scratch[HR_REPORT_SIZE];
  while (hid_read_timeout(handle_, scratch, sizeof scratch, 0) > 0) {
  }
}

void HidDevice::DoActivate() { enable_ = true; }

void HidDevice::DoDeactivate() {
  enable_ = false;
  SendCommand(0.0, false);
}

void HidDevice::DoShutdown() {
  enable_ = false;
  if (handle_ != nullptr && !disconnected_) SendCommand(0.0, false);
  Close();
}

IoStatus HidDevice::Fail(IoStatus status, const char* what) noexcept {
  // hidapi's own message only says something for failed hidapi calls.
  const bool io_failure = status == IoStatus::kDisconnected;
  const wchar_t* w = io_failure && handle_ != nullptr ? hid_error(handle_) : nullptr;
  std::snprintf(last_error_.data(), last_error_.size(), "%s %s: %s%s%ls", uri_.c_str(),
                status == IoStatus::kDisconnected ? "disconnected" : ToString(status), what,
                w ? ": " : "", w ? w : L"");
  if (status == IoStatus::kDisconnected) disconnected_ = true;
  return status;
}

IoStatus HidDevice::DoRead(DeviceSample* out) noexcept {
  if (disconnected_) return IoStatus::kDisconnected;
  std::uint8_t buf[HR_REPORT_SIZE];
  bool malformed = false;
  auto consume = [&](int n) {
    const hr_reason r = link_->OnReport(buf, static_cast<std::size_t>(n), NowNs(), &newest_);
    if (r != HR_OK && r != HR_ERR_DUPLICATE && r != HR_ERR_OUT_OF_ORDER) malformed = true;
  };
  // Bounded: at most one kernel queue's worth (hidraw keeps 64 reports), so a
  // device that produces reports faster than they can be read cannot hold the
  // tick forever; what is left is drained by the next Read.
  auto drain = [&]() -> bool {
    for (int i = 0; i < kMaxDrainPerRead; ++i) {
      const int n = hid_read_timeout(handle_, buf, sizeof buf, 0);
      if (n < 0) return false;
      if (n == 0) return true;
      consume(n);
    }
    return true;
  };
  if (!drain()) return Fail(IoStatus::kDisconnected, "read failed");
  if (link_->pending() == 0) {
    const int n = hid_read_timeout(handle_, buf, sizeof buf, options_.read_timeout_ms);
    if (n < 0) return Fail(IoStatus::kDisconnected, "read failed");
    if (n > 0) {
      consume(n);
      if (!drain()) return Fail(IoStatus::kDisconnected, "read failed");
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

IoStatus HidDevice::SendCommand(double force_N, bool enable) noexcept {
  if (disconnected_ || handle_ == nullptr) return IoStatus::kDisconnected;
  std::uint8_t buf[HR_REPORT_SIZE];
  link_->MakeCommand(force_N, enable, NowNs(), buf);
  const int n = hid_write(handle_, buf, sizeof buf);
  link_->OnCommandSent(n == static_cast<int>(sizeof buf));
  if (n < 0) return Fail(IoStatus::kDisconnected, "write failed");
  if (n != static_cast<int>(sizeof buf)) return Fail(IoStatus::kProtocolError, "short write");
  return IoStatus::kOk;
}

IoStatus HidDevice::DoWrite(double force_N) noexcept { return SendCommand(force_N, enable_); }

std::string HidDevice::Diagnostics() const {
  return FormatDiagnostics(last_error_.data(), link_.get());
}

DeviceInfo HidDevice::Info() const {
  DeviceInfo info;
  info.uri = uri_;
  info.kind = "hid";
  info.name = "hapticrig rig (HID) at " + (path_.empty() ? std::string("?") : path_);
  if (link_) FillInfoFromDescription(link_->description(), &info);
  return info;
}

}  // namespace hapticrig
