#include "hapticrig/transport/hid_device.h"

#include <hidapi/hidapi.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <cwchar>
#include <stdexcept>

#include "hapticrig/common/check.h"

namespace hapticrig {
namespace {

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

namespace {
RigDeviceOptions RigOptions(const HidDeviceOptions& o) {
  RigDeviceOptions r;
  r.read_timeout_ms = o.read_timeout_ms;
  r.watchdog_timeout_ms = o.watchdog_timeout_ms;
  return r;
}
}  // namespace

HidReportTransport::HidReportTransport(RigSelector selector, std::string path)
    : selector_(std::move(selector)), path_(std::move(path)) {
  uri_ = FormatRigUri(selector_);
}

HidReportTransport::~HidReportTransport() { Close(); }

void HidReportTransport::Close() noexcept {
  if (handle_ != nullptr) hid_close(handle_);
  handle_ = nullptr;
}

std::string HidReportTransport::name() const {
  return "hapticrig rig (HID) at " + (path_.empty() ? std::string("?") : path_);
}

void HidReportTransport::LearnSerial(const std::string& serial) {
  if (selector_.serial.empty()) {
    selector_.serial = serial;
    uri_ = FormatRigUri(selector_);
  }
}

std::size_t HidReportTransport::Open(std::uint8_t* description, std::size_t capacity) {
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
  const std::size_t len = std::min(static_cast<std::size_t>(n), capacity);
  std::memcpy(description, buf, len);
  // Discard what queued up before we were listening; it is not part of the session.
  std::uint8_t scratch[HR_REPORT_SIZE];
  while (hid_read_timeout(handle_, scratch, sizeof scratch, 0) > 0) {
  }
  return len;
}

void HidReportTransport::KeepError() noexcept {
  const wchar_t* w = handle_ != nullptr ? hid_error(handle_) : nullptr;
  std::snprintf(error_.data(), error_.size(), "%ls", w ? w : L"");
}

int HidReportTransport::ReadReport(std::uint8_t* buffer, std::size_t capacity,
                                   int timeout_ms) noexcept {
  if (handle_ == nullptr) return -1;
  // hidraw hands over one report of at most the report size; a longer one is cut there.
  const int n = hid_read_timeout(handle_, buffer, std::min<std::size_t>(capacity, HR_REPORT_SIZE),
                                 timeout_ms);
  if (n < 0) KeepError();
  return n;
}

int HidReportTransport::WriteReport(const std::uint8_t* report, std::size_t length,
                                    int /*wait_ms: hid_write blocks*/) noexcept {
  if (handle_ == nullptr) return -1;
  const int n = hid_write(handle_, report, length);
  if (n < 0) KeepError();
  return n;
}

HidDevice::HidDevice(const std::string& uri, HidDeviceOptions options)
    : HidDevice(std::make_unique<HidReportTransport>(ParseRigUri(uri, "hid", HR_USB_PID_HID), ""),
                options) {}

HidDevice::HidDevice(std::unique_ptr<HidReportTransport> transport, HidDeviceOptions options)
    : RigDevice(std::move(transport), RigOptions(options)),
      hid_(static_cast<HidReportTransport*>(&this->transport())) {}

std::unique_ptr<HidDevice> HidDevice::FromPath(const std::string& path, HidDeviceOptions options) {
  if (path.empty()) ThrowInvalid("hid: device path must not be empty (e.g. /dev/hidraw0)");
  RigSelector s{"hid", HR_USB_VID, HR_USB_PID_HID, ""};
  return std::unique_ptr<HidDevice>(
      new HidDevice(std::make_unique<HidReportTransport>(std::move(s), path), options));
}

}  // namespace hapticrig
