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

namespace {
RigDeviceOptions RigOptions(const UsbDeviceOptions& o) {
  RigDeviceOptions r;
  r.read_timeout_ms = o.read_timeout_ms;
  r.watchdog_timeout_ms = o.watchdog_timeout_ms;
  return r;
}
}  // namespace

UsbReportTransport::UsbReportTransport(RigSelector selector, UsbDeviceOptions options)
    : selector_(std::move(selector)), options_(options) {
  if (options_.in_transfers < 1 || options_.in_transfers > 16) {
    ThrowInvalid("usb: in_transfers must be in [1, 16], got ", options_.in_transfers);
  }
}

UsbReportTransport::~UsbReportTransport() { Close(); }

void UsbReportTransport::LearnSerial(const std::string& serial) {
  if (selector_.serial.empty()) selector_.serial = serial;
}

std::size_t UsbReportTransport::Open(std::uint8_t* description, std::size_t capacity) {
  ctx_ = InitContext();
  gone_ = false;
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
    throw std::runtime_error("usb: no rig " + uri() + " is attached" +
                             (seen.empty() ? std::string() : " (seen:" + seen + ")") +
                             "; `hapticrig devices` lists attached rigs");
  }
  libusb_set_auto_detach_kernel_driver(handle_, 1);
  int r = libusb_claim_interface(handle_, 0);
  if (r != 0) {
    Close();
    throw std::runtime_error("usb: " + uri() + ": cannot claim interface 0: " + UsbError(r));
  }
  claimed_ = true;
  std::uint8_t buf[HR_REPORT_SIZE];
  r = libusb_control_transfer(
      handle_, LIBUSB_ENDPOINT_IN | LIBUSB_REQUEST_TYPE_VENDOR | LIBUSB_RECIPIENT_INTERFACE,
      HR_USB_REQUEST_GET_DESCRIPTION, 0, 0, buf, sizeof buf,
      static_cast<unsigned>(options_.control_timeout_ms));
  if (r < 0) {
    Close();
    throw std::runtime_error("usb: " + uri() + ": description request failed: " + UsbError(r));
  }
  const std::size_t len = std::min(static_cast<std::size_t>(r), capacity);
  std::memcpy(description, buf, len);
  in_buffers_.resize(static_cast<std::size_t>(options_.in_transfers));
  for (int i = 0; i < options_.in_transfers; ++i) {
    libusb_transfer* t = libusb_alloc_transfer(0);
    libusb_fill_interrupt_transfer(t, handle_, HR_USB_EP_STATE_IN, in_buffers_[i].data(),
                                   HR_REPORT_SIZE, &UsbReportTransport::OnInComplete, this, 0);
    in_.push_back(t);
    r = libusb_submit_transfer(t);
    if (r != 0) {
      Close();
      throw std::runtime_error("usb: " + uri() + ": cannot submit IN transfer: " + UsbError(r));
    }
    ++in_flight_;
  }
  out_ = libusb_alloc_transfer(0);
  libusb_fill_interrupt_transfer(out_, handle_, HR_USB_EP_COMMAND_OUT, out_buffer_.data(),
                                 HR_REPORT_SIZE, &UsbReportTransport::OnOutComplete, this, 0);
  return len;
}

void UsbReportTransport::OnInComplete(libusb_transfer* t) {
  auto* self = static_cast<UsbReportTransport*>(t->user_data);
  const IoStatus s = MapTransferStatus(t->status);
  if (s == IoStatus::kOk) {
    self->queue_.Push(t->buffer, static_cast<std::size_t>(t->actual_length));
  } else if (s != IoStatus::kTimeout && self->transfer_error_ == IoStatus::kOk) {
    self->transfer_error_ = s;
    self->transfer_error_code_ = t->status;
  }
  // Keep the endpoint polled unless the device is gone or we are cancelling.
  if (t->status == LIBUSB_TRANSFER_COMPLETED && !self->gone_ && libusb_submit_transfer(t) == 0) {
    return;
  }
  --self->in_flight_;
}

void UsbReportTransport::OnOutComplete(libusb_transfer* t) {
  auto* self = static_cast<UsbReportTransport*>(t->user_data);
  self->out_busy_ = false;
  const IoStatus s = MapTransferStatus(t->status);
  if (s != IoStatus::kOk && s != IoStatus::kTimeout && self->transfer_error_ == IoStatus::kOk) {
    self->transfer_error_ = s;
    self->transfer_error_code_ = t->status;
  }
}

int UsbReportTransport::Error(IoStatus status, const char* what, int code) noexcept {
  std::snprintf(error_.data(), error_.size(), "%s%s%s", what, code != 0 ? ": " : "",
                code != 0 ? DescribeTransferStatus(code) : "");
  error_status_ = status;
  if (status == IoStatus::kDisconnected) gone_ = true;
  return -1;
}

bool UsbReportTransport::PumpEvents(int timeout_ms) noexcept {
  timeval tv{timeout_ms / 1000, (timeout_ms % 1000) * 1000};
  const int r = libusb_handle_events_timeout_completed(ctx_, &tv, nullptr);
  if (r == LIBUSB_ERROR_NO_DEVICE) {
    Error(IoStatus::kDisconnected, "event handling failed", 0);
    return false;
  }
  if (transfer_error_ != IoStatus::kOk) {
    const IoStatus s = transfer_error_;
    transfer_error_ = IoStatus::kOk;
    Error(s, "transfer failed", transfer_error_code_);
    return false;
  }
  return true;
}

int UsbReportTransport::Pop(std::uint8_t* buffer, std::size_t capacity) noexcept {
  UsbFrameQueue::Frame f;
  if (!queue_.Pop(&f)) return 0;
  const std::size_t n = std::min(f.length, capacity);
  if (n > 0) std::memcpy(buffer, f.data.data(), n);
  return static_cast<int>(n);
}

int UsbReportTransport::ReadReport(std::uint8_t* buffer, std::size_t capacity,
                                   int timeout_ms) noexcept {
  if (gone_ || handle_ == nullptr) return Error(IoStatus::kDisconnected, "the rig is gone", 0);
  if (queue_.size() == 0 && !PumpEvents(0)) return -1;
  if (queue_.size() == 0 && timeout_ms > 0) {
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    while (queue_.size() == 0) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                            deadline - std::chrono::steady_clock::now())
                            .count();
      if (left <= 0) break;
      if (!PumpEvents(static_cast<int>(left))) return -1;
    }
  }
  if (queue_.size() > 0) return Pop(buffer, capacity);
  if (in_flight_ == 0) return Error(IoStatus::kProtocolError, "no IN transfer left in flight", 0);
  return 0;
}

int UsbReportTransport::WriteReport(const std::uint8_t* report, std::size_t length,
                                    int wait_ms) noexcept {
  if (gone_ || handle_ == nullptr) return Error(IoStatus::kDisconnected, "the rig is gone", 0);
  length = std::min(length, out_buffer_.size());
  if (wait_ms > 0) {
    // Synchronous (shutdown): the report has left when this returns.
    std::uint8_t buf[HR_REPORT_SIZE];
    std::memcpy(buf, report, length);
    int sent = 0;
    const int r = libusb_interrupt_transfer(handle_, HR_USB_EP_COMMAND_OUT, buf,
                                            static_cast<int>(length), &sent,
                                            static_cast<unsigned>(wait_ms));
    if (r == LIBUSB_ERROR_NO_DEVICE) return Error(IoStatus::kDisconnected, "write failed", 0);
    if (r != 0) return Error(IoStatus::kProtocolError, "synchronous write failed", 0);
    return sent;
  }
  if (out_busy_ && !PumpEvents(0)) return -1;
  if (out_busy_) {
    // The previous command has not left: the device is not polling its OUT
    // endpoint. Sending another would queue stale commands behind it.
    return Error(IoStatus::kProtocolError, "previous command still pending on the OUT endpoint",
                 0);
  }
  std::memcpy(out_buffer_.data(), report, length);
  out_->length = static_cast<int>(length);
  out_busy_ = true;
  const int r = libusb_submit_transfer(out_);
  if (r != 0) {
    out_busy_ = false;
    return Error(r == LIBUSB_ERROR_NO_DEVICE ? IoStatus::kDisconnected : IoStatus::kProtocolError,
                 "cannot submit the command", 0);
  }
  return static_cast<int>(length);
}

void UsbReportTransport::Close() noexcept {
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

UsbDevice::UsbDevice(const std::string& uri, UsbDeviceOptions options)
    : RigDevice(std::make_unique<UsbReportTransport>(ParseRigUri(uri, "usb", HR_USB_PID_VENDOR),
                                                     options),
                RigOptions(options)),
      usb_(static_cast<UsbReportTransport*>(&transport())) {}

}  // namespace hapticrig
