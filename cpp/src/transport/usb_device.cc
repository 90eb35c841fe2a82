#include "hapticrig/transport/usb_device.h"

#include <libusb-1.0/libusb.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>

#include "hapticrig/common/check.h"

namespace hapticrig {
namespace {

std::int64_t NowNs() noexcept {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::string UsbError(int code) { return libusb_strerror(static_cast<libusb_error>(code)); }

libusb_context* InitContext() {
  libusb_context* ctx = nullptr;
  const int r = libusb_init(&ctx);
  if (r != 0) {
    throw std::runtime_error("usb: libusb cannot be initialised (" + UsbError(r) +
                             "); is usbfs (/dev/bus/usb) available?");
  }
  return ctx;
}

std::string ReadString(libusb_device_handle* h, std::uint8_t index) {
  if (index == 0) return "";
  unsigned char buf[128];
  const int n = libusb_get_string_descriptor_ascii(h, index, buf, sizeof buf);
  return n > 0 ? std::string(reinterpret_cast<char*>(buf), static_cast<std::size_t>(n)) : "";
}

}  // namespace

IoStatus MapTransferStatus(int status) noexcept {
  switch (status) {
    case LIBUSB_TRANSFER_COMPLETED: return IoStatus::kOk;
    case LIBUSB_TRANSFER_TIMED_OUT:
    case LIBUSB_TRANSFER_CANCELLED: return IoStatus::kTimeout;
    case LIBUSB_TRANSFER_NO_DEVICE: return IoStatus::kDisconnected;
    default: return IoStatus::kProtocolError;
  }
}

const char* DescribeTransferStatus(int status) noexcept {
  switch (status) {
    case LIBUSB_TRANSFER_COMPLETED: return "completed";
    case LIBUSB_TRANSFER_ERROR: return "transfer error";
    case LIBUSB_TRANSFER_TIMED_OUT: return "timed out";
    case LIBUSB_TRANSFER_CANCELLED: return "cancelled";
    case LIBUSB_TRANSFER_STALL: return "endpoint stalled";
    case LIBUSB_TRANSFER_NO_DEVICE: return "no device";
    case LIBUSB_TRANSFER_OVERFLOW: return "device sent more than requested (overflow)";
  }
  return "unknown transfer status";
}

void UsbFrameQueue::Push(const std::uint8_t* data, std::size_t length) noexcept {
  if (count_ == kCapacity) {  // drop the oldest
    head_ = (head_ + 1) % kCapacity;
    --count_;
    ++dropped_;
  }
  Frame& f = frames_[(head_ + count_) % kCapacity];
  f.length = std::min(length, f.data.size());
  if (f.length > 0) std::memcpy(f.data.data(), data, f.length);
  ++count_;
}

bool UsbFrameQueue::Pop(Frame* out) noexcept {
  if (count_ == 0) return false;
  *out = frames_[head_];
  head_ = (head_ + 1) % kCapacity;
  --count_;
  return true;
}

std::vector<UsbRigEntry> EnumerateUsbRigs(std::uint16_t vendor_id, std::uint16_t product_id) {
  libusb_context* ctx = InitContext();
  std::vector<UsbRigEntry> rigs;
  libusb_device** list = nullptr;
  const ssize_t n = libusb_get_device_list(ctx, &list);
  for (ssize_t i = 0; i < n; ++i) {
    libusb_device_descriptor desc;
    if (libusb_get_device_descriptor(list[i], &desc) != 0) continue;
    if (desc.idVendor != vendor_id || desc.idProduct != product_id) continue;
    UsbRigEntry e;
    e.bus = libusb_get_bus_number(list[i]);
    e.address = libusb_get_device_address(list[i]);
    e.vendor_id = desc.idVendor;
    e.product_id = desc.idProduct;
    libusb_device_handle* h = nullptr;
    const int r = libusb_open(list[i], &h);
    if (r == 0) {
      e.serial = ReadString(h, desc.iSerialNumber);
      e.product = ReadString(h, desc.iProduct);
      libusb_close(h);
    } else {
      e.error = "cannot open (" + UsbError(r) +
                "); install rig/udev/70-hapticrig.rules and join the plugdev group";
    }
    e.uri = FormatRigUri(RigSelector{"usb", e.vendor_id, e.product_id, e.serial});
    rigs.push_back(std::move(e));
  }
  if (list != nullptr) libusb_free_device_list(list, 1);
  libusb_exit(ctx);
  return rigs;
}

UsbDevice::UsbDevice(const std::string& uri, UsbDeviceOptions options)
    : selector_(ParseRigUri(uri, "usb", HR_USB_PID_VENDOR)), options_(options) {
  if (options_.read_timeout_ms < 0 || options_.read_timeout_ms > 1000) {
    ThrowInvalid("usb: read timeout must be in [0, 1000] ms, got ", options_.read_timeout_ms,
                 " ms");
  }
  if (options_.in_transfers < 1 || options_.in_transfers > 16) {
    ThrowInvalid("usb: in_transfers must be in [1, 16], got ", options_.in_transfers);
  }
  if (options_.watchdog_timeout_ms < HR_WATCHDOG_MS_MIN ||
      options_.watchdog_timeout_ms > HR_WATCHDOG_MS_MAX) {
    ThrowInvalid("usb: watchdog timeout must be in [", HR_WATCHDOG_MS_MIN, ", ",
                 HR_WATCHDOG_MS_MAX, "] ms, got ", options_.watchdog_timeout_ms, " ms");
  }
  uri_ = FormatRigUri(selector_);
}

UsbDevice::~UsbDevice() {
  if (ctx_ != nullptr) {
    SafeStop();
    Teardown();
  }
}

void UsbDevice::DoConfigure() {
  ctx_ = InitContext();
  libusb_device** list = nullptr;
  const ssize_t n = libusb_get_device_list(ctx_, &list);
  std::string seen;
  for (ssize_t i = 0; i < n && handle_ == nullptr; ++i) {
    libusb_device_descriptor desc;
    if (libusb_get_device_descriptor(list[i], &desc) != 0) continue;
    if (desc.idVendor != selector_.vendor_id || desc.idProduct != selector_.product_id) continue;
    libusb_device_handle* h = nullptr;
    const int r = libusb_open(list[i], &h);
    if (r != 0) {
      seen += " (one rig could not be opened: " + UsbError(r) + ")";
      continue;
    }
    const std::string serial = ReadString(h, desc.iSerialNumber);
    if (!selector_.serial.empty() && serial != selector_.serial) {
      seen += " " + serial;
      libusb_close(h);
      continue;
    }
    handle_ = h;
    if (selector_.serial.empty()) selector_.serial = serial;
  }
  if (list != nullptr) libusb_free_device_list(list, 1);
  if (handle_ == nullptr) {
    libusb_exit(ctx_);
    ctx_ = nullptr;
    throw std::runtime_error("usb: no rig " + uri_ + " is attached" +
                             (seen.empty() ? std::string() : " (seen:" + seen + ")") +
                             "; `hapticrig devices` lists attached rigs");
  }
  uri_ = FormatRigUri(selector_);
  libusb_set_auto_detach_kernel_driver(handle_, 1);
  int r = libusb_claim_interface(handle_, 0);
  if (r != 0) {
    Teardown();
    throw std::runtime_error("usb: " + uri_ + ": cannot claim interface 0: " + UsbError(r));
  }
  claimed_ = true;
  std::uint8_t buf[HR_REPORT_SIZE];
  r = libusb_control_transfer(
      handle_, LIBUSB_ENDPOINT_IN | LIBUSB_REQUEST_TYPE_VENDOR | LIBUSB_RECIPIENT_INTERFACE,
      HR_USB_REQUEST_GET_DESCRIPTION, 0, 0, buf, sizeof buf,
      static_cast<unsigned>(options_.control_timeout_ms));
  if (r < 0) {
    Teardown();
    throw std::runtime_error("usb: " + uri_ + ": description request failed: " + UsbError(r));
  }
  hr_description_report d;
  const hr_reason reason = hr_decode_description(buf, static_cast<std::size_t>(r), &d);
  if (reason != HR_OK) {
    Teardown();
    throw std::runtime_error("usb: " + uri_ + ": description report rejected (" +
                             std::string(hr_reason_name(reason)) + ", " + std::to_string(r) +
                             " bytes)");
  }
  link_ = std::make_unique<RigLink>(d, options_.watchdog_timeout_ms);
  in_buffers_.resize(static_cast<std::size_t>(options_.in_transfers));
  for (int i = 0; i < options_.in_transfers; ++i) {
    libusb_transfer* t = libusb_alloc_transfer(0);
    libusb_fill_interrupt_transfer(t, handle_, HR_USB_EP_STATE_IN, in_buffers_[i].data(),
                                   HR_REPORT_SIZE, &UsbDevice::OnInComplete, this, 0);
    in_.push_back(t);
    r = libusb_submit_transfer(t);
    if (r != 0) {
      Teardown();
      throw std::runtime_error("usb: " + uri_ + ": cannot submit IN transfer: " + UsbError(r));
    }
    ++in_flight_;
  }
  out_ = libusb_alloc_transfer(0);
  libusb_fill_interrupt_transfer(out_, handle_, HR_USB_EP_COMMAND_OUT, out_buffer_.data(),
                                 HR_REPORT_SIZE, &UsbDevice::OnOutComplete, this, 0);
}

void UsbDevice::OnInComplete(libusb_transfer* t) {
  auto* self = static_cast<UsbDevice*>(t->user_data);
  const IoStatus s = MapTransferStatus(t->status);
  if (s == IoStatus::kOk) {
    self->queue_.Push(t->buffer, static_cast<std::size_t>(t->actual_length));
  } else if (s != IoStatus::kTimeout && self->transfer_error_ == IoStatus::kOk) {
    self->transfer_error_ = s;
    self->transfer_error_code_ = t->status;
  }
  // Keep the endpoint polled unless the device is gone or we are cancelling.
  if (t->status == LIBUSB_TRANSFER_COMPLETED && !self->disconnected_ &&
      libusb_submit_transfer(t) == 0) {
    return;
  }
  --self->in_flight_;
}

void UsbDevice::OnOutComplete(libusb_transfer* t) {
  auto* self = static_cast<UsbDevice*>(t->user_data);
  self->out_busy_ = false;
  const IoStatus s = MapTransferStatus(t->status);
  self->link_->OnCommandSent(s == IoStatus::kOk);
  if (s != IoStatus::kOk && s != IoStatus::kTimeout && self->transfer_error_ == IoStatus::kOk) {
    self->transfer_error_ = s;
    self->transfer_error_code_ = t->status;
  }
}

IoStatus UsbDevice::Fail(IoStatus status, const char* what, int code) noexcept {
  std::snprintf(last_error_.data(), last_error_.size(), "%s %s: %s%s%s", uri_.c_str(),
                status == IoStatus::kDisconnected ? "disconnected" : ToString(status), what,
                code != 0 ? ": " : "", code != 0 ? DescribeTransferStatus(code) : "");
  if (status == IoStatus::kDisconnected) disconnected_ = true;
  return status;
}

IoStatus UsbDevice::PumpEvents(int timeout_ms) noexcept {
  timeval tv{timeout_ms / 1000, (timeout_ms % 1000) * 1000};
  const int r = libusb_handle_events_timeout_completed(ctx_, &tv, nullptr);
  if (r == LIBUSB_ERROR_NO_DEVICE) return Fail(IoStatus::kDisconnected, "event handling failed", 0);
  if (transfer_error_ != IoStatus::kOk) {
    const IoStatus s = transfer_error_;
    transfer_error_ = IoStatus::kOk;
    return Fail(s, "transfer failed", transfer_error_code_);
  }
  return IoStatus::kOk;
}

IoStatus UsbDevice::DoRead(DeviceSample* out) noexcept {
  if (disconnected_) return IoStatus::kDisconnected;
  IoStatus s = PumpEvents(0);
  if (s != IoStatus::kOk) return s;
  bool malformed = false;
  auto drain = [&] {
    UsbFrameQueue::Frame f;
    while (queue_.Pop(&f)) {
      const hr_reason r = link_->OnReport(f.data.data(), f.length, NowNs(), &newest_);
      if (r != HR_OK && r != HR_ERR_DUPLICATE && r != HR_ERR_OUT_OF_ORDER) malformed = true;
    }
  };
  drain();
  if (link_->pending() == 0 && options_.read_timeout_ms > 0) {
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(options_.read_timeout_ms);
    while (link_->pending() == 0 && queue_.size() == 0) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                            deadline - std::chrono::steady_clock::now())
                            .count();
      if (left <= 0) break;
      s = PumpEvents(static_cast<int>(left));
      if (s != IoStatus::kOk) return s;
    }
    drain();
  }
  if (in_flight_ == 0 && !disconnected_) {
    return Fail(IoStatus::kProtocolError, "no IN transfer left in flight", 0);
  }
  if (link_->pending() == 0) {
    if (malformed) return Fail(IoStatus::kProtocolError, "only malformed reports arrived", 0);
    link_->CountTimeout();
    return IoStatus::kTimeout;
  }
  link_->MarkUsed();
  *out = newest_;
  const bool estop = (newest_.status_flags & HR_STATUS_EMERGENCY_STOP) != 0;
  const bool tripped = enable_ && (newest_.status_flags & HR_STATUS_WATCHDOG_TRIPPED) != 0;
  if (estop || tripped) {
    return Fail(IoStatus::kFault,
                estop ? "emergency stop is active"
                      : "device watchdog tripped (commands arrived too late)",
                0);
  }
  return IoStatus::kOk;
}

IoStatus UsbDevice::SendCommand(double force_N, bool enable) noexcept {
  if (disconnected_ || handle_ == nullptr) return IoStatus::kDisconnected;
  if (out_busy_) {
    const IoStatus s = PumpEvents(0);
    if (s != IoStatus::kOk) return s;
  }
  if (out_busy_) {
    // The previous command has not left: the device is not polling its OUT
    // endpoint. Sending another would queue stale commands behind it.
    return Fail(IoStatus::kProtocolError, "previous command still pending on the OUT endpoint",
                0);
  }
  link_->MakeCommand(force_N, enable, NowNs(), out_buffer_.data());
  out_busy_ = true;
  const int r = libusb_submit_transfer(out_);
  if (r != 0) {
    out_busy_ = false;
    link_->OnCommandSent(false);
    return Fail(r == LIBUSB_ERROR_NO_DEVICE ? IoStatus::kDisconnected : IoStatus::kProtocolError,
                "cannot submit the command", 0);
  }
  return IoStatus::kOk;
}

IoStatus UsbDevice::DoWrite(double force_N) noexcept { return SendCommand(force_N, enable_); }

void UsbDevice::DoActivate() { enable_ = true; }

void UsbDevice::DoDeactivate() {
  enable_ = false;
  SendCommand(0.0, false);
}

void UsbDevice::DoShutdown() {
  enable_ = false;
  Teardown();
}

void UsbDevice::Teardown() noexcept {
  if (handle_ != nullptr && link_ && !disconnected_) {
    // Best effort: a synchronous zero-force, disabled command.
    std::uint8_t buf[HR_REPORT_SIZE];
    link_->MakeCommand(0.0, false, NowNs(), buf);
    int sent = 0;
    const int r = libusb_interrupt_transfer(handle_, HR_USB_EP_COMMAND_OUT, buf, sizeof buf,
                                            &sent, 50);
    link_->OnCommandSent(r == 0 && sent == static_cast<int>(sizeof buf));
  }
  for (libusb_transfer* t : in_) libusb_cancel_transfer(t);
  if (out_busy_ && out_ != nullptr) libusb_cancel_transfer(out_);
  // Let the cancellations complete (bounded: 20 x 10 ms).
  for (int i = 0; i < 20 && ctx_ != nullptr && (in_flight_ > 0 || out_busy_); ++i) {
    timeval tv{0, 10000};
    libusb_handle_events_timeout_completed(ctx_, &tv, nullptr);
  }
  if (in_flight_ == 0) {
    for (libusb_transfer* t : in_) libusb_free_transfer(t);
    in_.clear();
  }
  if (!out_busy_ && out_ != nullptr) {
    libusb_free_transfer(out_);
    out_ = nullptr;
  }
  if (claimed_) libusb_release_interface(handle_, 0);
  claimed_ = false;
  if (handle_ != nullptr) libusb_close(handle_);
  handle_ = nullptr;
  if (ctx_ != nullptr && in_.empty() && out_ == nullptr) {
    libusb_exit(ctx_);
    ctx_ = nullptr;
  }
}

std::string UsbDevice::Diagnostics() const {
  return FormatDiagnostics(last_error_.data(), link_.get());
}

DeviceInfo UsbDevice::Info() const {
  DeviceInfo info;
  info.uri = uri_;
  info.kind = "usb";
  info.name = "hapticrig rig (vendor-class USB)";
  if (link_) FillInfoFromDescription(link_->description(), &info);
  return info;
}

}  // namespace hapticrig
