#pragma once
/// @file
/// A rig with vendor-class firmware (no HID stack), through libusb-1.0.
///
/// URI: usb://VID:PID[/SERIAL] (hex; default 1209:4853, rig/protocol.md).
/// The device has one vendor interface (0) with an interrupt IN endpoint 0x81
/// carrying STATE reports and an interrupt OUT endpoint 0x02 taking COMMAND
/// reports, each exactly the 64 bytes of the HID variant (report ID first).
/// The DESCRIPTION report is read with the control request
/// bmRequestType 0xC1 (IN | vendor | interface), bRequest 0x01, wIndex 0.
///
/// UsbReportTransport moves the reports with asynchronous I/O: Open()
/// submits UsbDeviceOptions::in_transfers interrupt IN transfers that are
/// resubmitted from their callback, so the endpoint is always polled.
/// Callbacks run inside libusb event handling, which only ReadReport and
/// WriteReport drive (libusb_handle_events_timeout_completed, zero timeout
/// while reports are queued), so the tick never blocks longer than
/// read_timeout_ms and no thread is needed. Completed IN frames go into a
/// fixed ring (UsbFrameQueue) that ReadReport pops. A transfer completing
/// with LIBUSB_TRANSFER_NO_DEVICE is an error with kDisconnected; STALL,
/// ERROR and OVERFLOW are kProtocolError (MapTransferStatus). UsbDevice is
/// the RigDevice (rig_device.h) over it: the same lifecycle, draining and
/// IoStatus meanings as hid://.
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "hapticrig/device/device.h"
#include "hapticrig/transport/report_transport.h"
#include "hapticrig/transport/rig_device.h"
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

class UsbReportTransport final : public ReportTransport {
 public:
  UsbReportTransport(RigSelector selector, UsbDeviceOptions options);
  ~UsbReportTransport() override;

  std::size_t Open(std::uint8_t* description, std::size_t capacity) override;
  void LearnSerial(const std::string& serial) override;
  int ReadReport(std::uint8_t* buffer, std::size_t capacity, int timeout_ms) noexcept override;
  int WriteReport(const std::uint8_t* report, std::size_t length, int wait_ms) noexcept override;
  void Close() noexcept override;
  IoStatus error_status() const noexcept override { return error_status_; }
  const char* error_text() const noexcept override { return error_.data(); }
  bool is_open() const noexcept override { return handle_ != nullptr; }
  std::string uri() const override { return FormatRigUri(selector_); }
  const char* kind() const noexcept override { return "usb"; }
  std::string name() const override { return "hapticrig rig (vendor-class USB)"; }
  const char* description_source() const noexcept override { return "description report"; }
  std::uint64_t frames_dropped_overflow() const noexcept { return queue_.dropped_overflow(); }

 private:
  static void OnInComplete(libusb_transfer* transfer);
  static void OnOutComplete(libusb_transfer* transfer);
  int Error(IoStatus status, const char* what, int transfer_status) noexcept;
  bool PumpEvents(int timeout_ms) noexcept;  // false: an error was kept
  int Pop(std::uint8_t* buffer, std::size_t capacity) noexcept;

  RigSelector selector_;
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
  bool gone_ = false;
  IoStatus transfer_error_ = IoStatus::kOk;  // set by callbacks
  int transfer_error_code_ = 0;
  IoStatus error_status_ = IoStatus::kOk;
  std::array<char, 256> error_{};
};

class UsbDevice final : public RigDevice {
 public:
  explicit UsbDevice(const std::string& uri, UsbDeviceOptions options = {});
  std::uint64_t frames_dropped_overflow() const noexcept {
    return usb_->frames_dropped_overflow();
  }

 private:
  UsbReportTransport* usb_;
};

}  // namespace hapticrig
