#pragma once
/// @file
/// A rig behind the Linux hidraw driver, through hidapi (hidapi-hidraw).
///
/// URI: hid://VID:PID[/SERIAL] (hex; default 1209:4852, rig/protocol.md).
///
/// Configure(): open the hidraw node (by path, or the only/serial-matching rig
/// of VID:PID), read the DESCRIPTION feature report (HIDIOCGFEATURE), discard
/// queued reports. Activate(): commands carry ENABLE. Deactivate()/Shutdown():
/// a zero-force command with ENABLE clear.
///
/// Read(): drains the queued STATE reports (hid_read_timeout with 0 ms; at most
/// 64 per Read, the size of the kernel's hidraw queue) and returns the newest valid one, so the loop never runs on a stale sample (a
/// backlog in the hidraw queue is the usual cause of lag with HID devices);
/// if none is queued it waits up to read_timeout_ms for one.
///   kOk            fresh sample (older ones drained and counted stale)
///   kTimeout       hid_read_timeout returned 0: no report within the timeout;
///                  also when only duplicate or out-of-order reports came
///   kProtocolError only malformed reports came (short, wrong ID, unknown
///                  version, checksum, reserved bits, field range)
///   kFault         fresh sample with e-stop, or watchdog tripped while enabled
///   kDisconnected  hid_read_timeout returned -1 (device unplugged); see last_error()
/// Write(F): one COMMAND with host sequence +1, F converted to command units
/// and clamped to ±max_force; hid_write failing (-1) is kDisconnected.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hapticrig/device/device.h"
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

class HidDevice final : public Device {
 public:
  /// Selects by URI; the device is opened by Configure().
  explicit HidDevice(const std::string& uri, HidDeviceOptions options = {});
  /// Opens this hidraw path (e.g. from EnumerateHidRigs) instead of searching.
  static std::unique_ptr<HidDevice> FromPath(const std::string& path,
                                             HidDeviceOptions options = {});
  ~HidDevice() override;

  DeviceInfo Info() const override;
  /// last_error() (if any) and the link counters (FormatCounters).
  std::string Diagnostics() const override;
  const RigLinkCounters& counters() const noexcept { return link_->counters(); }
  LatencyStats latency() const noexcept { return link_->latency(); }
  const hr_description_report& description() const { return link_->description(); }
  /// Why the last tick-path call failed ("" if none), e.g.
  /// "hid://1209:4852/EMU0001 disconnected: read failed: ...".
  std::string last_error() const { return last_error_.data(); }
  const std::string& path() const noexcept { return path_; }
  bool has_link() const noexcept { return link_ != nullptr; }

 protected:
  void DoConfigure() override;
  void DoActivate() override;
  void DoDeactivate() override;
  void DoShutdown() override;
  IoStatus DoRead(DeviceSample* out) noexcept override;
  IoStatus DoWrite(double force_N) noexcept override;

 private:
  HidDevice(RigSelector selector, std::string path, HidDeviceOptions options);
  IoStatus Fail(IoStatus status, const char* what) noexcept;
  IoStatus SendCommand(double force_N, bool enable) noexcept;
  void Close() noexcept;

  RigSelector selector_;
  std::string path_;
  std::string uri_;
  HidDeviceOptions options_;
  hid_device_* handle_ = nullptr;
  std::unique_ptr<RigLink> link_;
  bool enable_ = false;
  bool disconnected_ = false;
  DeviceSample newest_;
  std::array<char, 512> last_error_{};
};

}  // namespace hapticrig
