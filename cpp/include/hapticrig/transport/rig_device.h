#pragma once
/// @file
/// A rig (reference firmware, rig/protocol.md) behind any ReportTransport:
/// the Device lifecycle and the host side of the protocol (RigLink), written
/// once for hid:// and usb://.
///
/// Configure(): open the transport, decode the DESCRIPTION report (refused
/// with its reason), start the RigLink. Activate(): commands carry ENABLE.
/// Deactivate()/Shutdown(): a zero-force command with ENABLE clear.
///
/// Read(): drains the queued STATE reports (ReadReport with 0 ms, at most 64
/// per Read, the size of the kernel's hidraw queue) and returns the newest
/// valid one, so the loop never runs on a stale sample; if none is queued it
/// waits up to read_timeout_ms for one.
///   kOk            fresh sample (older ones drained and counted stale)
///   kTimeout       no report within the timeout (the transport returned 0);
///                  also when only duplicate or out-of-order reports came
///   kProtocolError only malformed reports came (short, wrong ID, unknown
///                  version, checksum, reserved bits, field range), or the
///                  transport reported a link error (e.g. a stalled endpoint)
///   kFault         fresh sample with e-stop, or watchdog tripped while enabled
///   kDisconnected  the transport says the rig is gone; see last_error()
/// Write(F): one COMMAND with host sequence +1, F converted to command units
/// and clamped to ±max_force; a short write is kProtocolError.
#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "hapticrig/device/device.h"
#include "hapticrig/transport/report_transport.h"
#include "hapticrig/transport/rig_link.h"

namespace hapticrig {

struct RigDeviceOptions {
  int read_timeout_ms = 5;                 ///< longest wait for a fresh report per Read [ms]
  std::uint16_t watchdog_timeout_ms = 50;  ///< device zeroes force after this silence [ms]
  /// Throws std::invalid_argument naming the bad field ("<kind>: ...").
  void Validate(const char* kind) const;
};

class RigDevice : public Device {
 public:
  RigDevice(std::unique_ptr<ReportTransport> transport, RigDeviceOptions options);
  ~RigDevice() override;

  DeviceInfo Info() const override;
  /// last_error() (if any) and the link counters (FormatCounters).
  std::string Diagnostics() const override;
  const RigLinkCounters& counters() const noexcept { return link_->counters(); }
  LatencyStats latency() const noexcept { return link_->latency(); }
  const hr_description_report& description() const { return link_->description(); }
  /// Why the last tick-path call failed ("" if none), e.g.
  /// "hid://1209:4852/EMU0001 disconnected: read failed: ...".
  std::string last_error() const { return last_error_.data(); }
  bool has_link() const noexcept { return link_ != nullptr; }

 protected:
  void DoConfigure() override;
  void DoActivate() override;
  void DoDeactivate() override;
  void DoShutdown() override;
  IoStatus DoRead(DeviceSample* out) noexcept override;
  IoStatus DoWrite(double force_N) noexcept override;
  ReportTransport& transport() noexcept { return *transport_; }
  const ReportTransport& transport() const noexcept { return *transport_; }

 private:
  IoStatus Fail(IoStatus status, const char* what) noexcept;
  IoStatus TransportFailed(const char* what) noexcept;
  IoStatus SendCommand(double force_N, bool enable, int wait_ms) noexcept;

  std::unique_ptr<ReportTransport> transport_;
  RigDeviceOptions options_;
  std::string uri_;
  std::unique_ptr<RigLink> link_;
  bool enable_ = false;
  bool disconnected_ = false;
  DeviceSample newest_;
  std::array<char, 512> last_error_{};
};

}  // namespace hapticrig
