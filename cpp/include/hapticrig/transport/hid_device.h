#pragma once
/// @file
/// A rig behind the Linux hidraw driver, through hidapi (hidapi-hidraw).
///
/// URI: hid://VID:PID[/SERIAL] (hex; default 1209:4852, rig/protocol.md).
///
/// HidReportTransport moves the reports: Open() opens the hidraw node (by
/// path, or the only/serial-matching rig of VID:PID), reads the DESCRIPTION
/// feature report (HIDIOCGFEATURE) and discards queued reports; ReadReport is
/// hid_read_timeout (0: no report yet, -1: the device is gone), WriteReport
/// hid_write. HidDevice is the RigDevice (rig_device.h) over it: lifecycle,
/// draining to the newest report and the IoStatus meanings are the same as usb://.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/transport/report_transport.h"
#include "hapticrig/transport/rig_device.h"
#include "hapticrig/transport/rig_link.h"

struct hid_device_;

namespace hapticrig {

struct HidDeviceOptions {
  int read_timeout_ms = 5;                 ///< longest wait for a fresh report per Read [ms]
  std::uint16_t watchdog_timeout_ms = 50;  ///< device zeroes force after this silence [ms]
};

/// One attached rig as hidapi enumerates it.
struct HidRigEntry {
  std::string path;          ///< /dev/hidrawN
  std::uint16_t vendor_id = 0;
  std::uint16_t product_id = 0;
  std::string serial;        ///< USB serial string (HID_UNIQ)
  std::string manufacturer;
  std::string product;
  std::string uri;           ///< hid://VID:PID/SERIAL
};

/// Rigs with this VID:PID attached now (hid_enumerate). Throws
/// std::runtime_error if hidapi cannot be initialised.
std::vector<HidRigEntry> EnumerateHidRigs(std::uint16_t vendor_id = HR_USB_VID,
                                          std::uint16_t product_id = HR_USB_PID_HID);

class HidReportTransport final : public ReportTransport {
 public:
  /// By selector (the rig of VID:PID, or the one with this serial), or by hidraw path.
  HidReportTransport(RigSelector selector, std::string path);
  ~HidReportTransport() override;

  std::size_t Open(std::uint8_t* description, std::size_t capacity) override;
  void LearnSerial(const std::string& serial) override;
  int ReadReport(std::uint8_t* buffer, std::size_t capacity, int timeout_ms) noexcept override;
  int WriteReport(const std::uint8_t* report, std::size_t length, int wait_ms) noexcept override;
  void Close() noexcept override;
  IoStatus error_status() const noexcept override { return IoStatus::kDisconnected; }
  const char* error_text() const noexcept override { return error_.data(); }
  bool is_open() const noexcept override { return handle_ != nullptr; }
  std::string uri() const override { return uri_; }
  const char* kind() const noexcept override { return "hid"; }
  std::string name() const override;
  const char* description_source() const noexcept override {
    return "description feature report";
  }
  const std::string& path() const noexcept { return path_; }

 private:
  void KeepError() noexcept;

  RigSelector selector_;
  std::string path_;
  std::string uri_;
  hid_device_* handle_ = nullptr;
  std::array<char, 256> error_{};
};

class HidDevice final : public RigDevice {
 public:
  /// Selects by URI; the device is opened by Configure().
  explicit HidDevice(const std::string& uri, HidDeviceOptions options = {});
  /// Opens this hidraw path (e.g. from EnumerateHidRigs) instead of searching.
  static std::unique_ptr<HidDevice> FromPath(const std::string& path,
                                             HidDeviceOptions options = {});
  const std::string& path() const noexcept { return hid_->path(); }

 private:
  HidDevice(std::unique_ptr<HidReportTransport> transport, HidDeviceOptions options);
  HidReportTransport* hid_;
};

}  // namespace hapticrig
