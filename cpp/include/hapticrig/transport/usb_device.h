#pragma once
/// @file
/// A rig with vendor-class firmware (no HID stack), through libusb-1.0.
///
/// URI: usb://VID:PID[/SERIAL] (hex; default 1209:4853, rig/protocol.md).
/// The device has one vendor interface (0) with an interrupt IN endpoint 0x81
/// carrying STATE reports and an interrupt OUT endpoint 0x01 taking COMMAND
/// reports, each exactly the 64 bytes of the HID variant (report ID first).
/// The DESCRIPTION report is read with the control request
/// bmRequestType 0xC1 (IN | vendor | interface), bRequest 0x01, wIndex 0.
///
/// Asynchronous I/O: Configure() submits UsbDeviceOptions::in_transfers
/// interrupt IN transfers that are resubmitted from their callback, so the
/// endpoint is always polled. Callbacks run inside libusb event handling,
/// which only Read()/Write() drive (libusb_handle_events_timeout_completed,
/// zero timeout while reports are queued), so the tick never blocks longer
/// than read_timeout_ms and no thread is needed. Completed IN frames go into a
/// fixed ring (UsbFrameQueue); Read() drains it through RigLink exactly as
/// HidDevice drains hidraw, with the same IoStatus meanings. A transfer
/// completing with LIBUSB_TRANSFER_NO_DEVICE is kDisconnected; STALL, ERROR
/// and OVERFLOW are kProtocolError (MapTransferStatus).
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/transport/rig_link.h"

struct libusb_context;
struct libusb_device_handle;
struct libusb_transfer;

namespace hapticrig {

struct UsbDeviceOptions {
  int read_timeout_ms = 5;                 ///< longest wait for a fresh report per Read [ms]
  std::uint16_t watchdog_timeout_ms = 50;  ///< device zeroes force after this silence [ms]
  int in_transfers = 4;                    ///< interrupt IN transfers kept in flight, 1..16
  int control_timeout_ms = 200;            ///< DESCRIPTION control request timeout [ms]
};

/// How a completed libusb transfer status (enum libusb_transfer_status, as
/// int) reaches the tick: COMPLETED -> kOk, TIMED_OUT and CANCELLED ->
/// kTimeout (no data, not an error), NO_DEVICE -> kDisconnected, ERROR,
/// STALL, OVERFLOW and anything unknown -> kProtocolError.
IoStatus MapTransferStatus(int libusb_transfer_status) noexcept;
/// "completed", "stall", "no device", ... for messages.
const char* DescribeTransferStatus(int libusb_transfer_status) noexcept;

/// Fixed-capacity FIFO of completed IN frames between the libusb callback
/// and Read(). Push never allocates; when full, the oldest frame is dropped
/// and counted (the tick only wants the newest anyway).
class UsbFrameQueue {
 public:
  static constexpr std::size_t kCapacity = 64;
  struct Frame {
    std::array<std::uint8_t, HR_REPORT_SIZE + 1> data{};  // +1: an oversize frame stays detectable
    std::size_t length = 0;
  };
  /// Stores `length` bytes (at most HR_REPORT_SIZE + 1 are kept).
  void Push(const std::uint8_t* data, std::size_t length) noexcept;
  /// Oldest frame, or false if empty.
  bool Pop(Frame* out) noexcept;
  std::size_t size() const noexcept { return count_; }
  std::uint64_t dropped_overflow() const noexcept { return dropped_; }

 private:
  std::array<Frame, kCapacity> frames_{};
  std::size_t head_ = 0, count_ = 0;
  std::uint64_t dropped_ = 0;
};

/// One attached vendor-class rig.
struct UsbRigEntry {
  int bus = 0, address = 0;
  std::uint16_t vendor_id = 0, product_id = 0;
  std::string serial;   ///< iSerialNumber string ("" if it could not be read)
  std::string product;
  std::string uri;      ///< usb://VID:PID/SERIAL
  std::string error;    ///< why the strings could not be read (e.g. permissions), or ""
};

/// Rigs with this VID:PID attached now. Throws std::runtime_error if libusb
/// cannot be initialised (e.g. no usbfs: "/dev/bus/usb" missing).
std::vector<UsbRigEntry> EnumerateUsbRigs(std::uint16_t vendor_id = HR_USB_VID,
                                          std::uint16_t product_id = HR_USB_PID_VENDOR);

class UsbDevice final : public Device {
 public:
  explicit UsbDevice(const std::string& uri, UsbDeviceOptions options = {});
  ~UsbDevice() override;

  DeviceInfo Info() const override;
  /// last_error() (if any) and the link counters (FormatCounters).
  std::string Diagnostics() const override;
  const RigLinkCounters& counters() const { return link_->counters(); }
  LatencyStats latency() const { return link_->latency(); }
  std::uint64_t frames_dropped_overflow() const noexcept { return queue_.dropped_overflow(); }
  std::string last_error() const { return last_error_.data(); }

 protected:
  void DoConfigure() override;
  void DoActivate() override;
  void DoDeactivate() override;
  void DoShutdown() override;
  IoStatus DoRead(DeviceSample* out) noexcept override;
  IoStatus DoWrite(double force_N) noexcept override;

 private:
  static void OnInComplete(libusb_transfer* transfer);
  static void OnOutComplete(libusb_transfer* transfer);
  IoStatus Fail(IoStatus status, const char* what, int libusb_code) noexcept;
  IoStatus PumpEvents(int timeout_ms) noexcept;
  IoStatus SendCommand(double force_N, bool enable) noexcept;
  void Teardown() noexcept;

  RigSelector selector_;
  std::string uri_;
  UsbDeviceOptions options_;
  libusb_context* ctx_ = nullptr;
  libusb_device_handle* handle_ = nullptr;
  bool claimed_ = false;
  std::vector<libusb_transfer*> in_;
  std::vector<std::array<std::uint8_t, HR_REPORT_SIZE>> in_buffers_;
  libusb_transfer* out_ = nullptr;
  std::array<std::uint8_t, HR_REPORT_SIZE> out_buffer_{};
  bool out_busy_ = false;
  int in_flight_ = 0;
  UsbFrameQueue queue_;
  std::unique_ptr<RigLink> link_;
  bool enable_ = false;
  bool disconnected_ = false;
  IoStatus transfer_error_ = IoStatus::kOk;  // set by callbacks
  int transfer_error_code_ = 0;
  DeviceSample newest_;
  std::array<char, 512> last_error_{};
};

}  // namespace hapticrig
