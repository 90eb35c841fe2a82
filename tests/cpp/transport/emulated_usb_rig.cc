#include "emulated_usb_rig.h"

#include <linux/usbdevice_fs.h>
#include <sys/ioctl.h>
#include <umockdev.h>

#include <cerrno>
#include <cstddef>
#include <cstring>
#include <stdexcept>

namespace hapticrig::testing {
namespace {

constexpr const char* kSysPath = "/devices/pci0000:00/0000:00:14.0/usb1/1-4";

std::string Hex(const std::vector<std::uint8_t>& b) {
  static const char* digits = "0123456789ABCDEF";
  std::string s;
  for (std::uint8_t c : b) {
    s += digits[c >> 4];
    s += digits[c & 15];
  }
  return s;
}

// Device descriptor + configuration (one vendor interface, two interrupt
// endpoints of 64 bytes polled every 1 ms), as the sysfs `descriptors` file.
std::vector<std::uint8_t> Descriptors() {
  const std::uint8_t vid_lo = HR_USB_VID & 0xFF, vid_hi = HR_USB_VID >> 8;
  const std::uint8_t pid_lo = HR_USB_PID_VENDOR & 0xFF, pid_hi = HR_USB_PID_VENDOR >> 8;
  return {
      // device
      18, 1, 0x00, 0x02, 0x00, 0x00, 0x00, 64, vid_lo, vid_hi, pid_lo, pid_hi, 0x00, 0x01, 1, 2,
      3, 1,
      // configuration: total 9 + 9 + 7 + 7 = 32
      9, 2, 32, 0, 1, 1, 0, 0x80, 50,
      // interface 0: vendor class, 2 endpoints
      9, 4, 0, 0, 2, 0xFF, 0x00, 0x00, 0,
      // endpoint 0x81 interrupt IN, 64 bytes, 1 ms
      7, 5, HR_USB_EP_STATE_IN, 3, 64, 0, 1,
      // endpoint 0x02 interrupt OUT, 64 bytes, 1 ms
      7, 5, HR_USB_EP_COMMAND_OUT, 3, 64, 0, 1};
}

EmulatedUsbRig::FirmwareFactory& Factory() {
  static EmulatedUsbRig::FirmwareFactory factory;
  return factory;
}

std::string DeviceDescription(const hr_description_report& d,
                              const std::vector<std::uint8_t>& descriptors) {
  char ids[32];
  std::snprintf(ids, sizeof ids, "%04x/%04x/100", HR_USB_VID, HR_USB_PID_VENDOR);
  char vid[8], pid[8];
  std::snprintf(vid, sizeof vid, "%04x", HR_USB_VID);
  std::snprintf(pid, sizeof pid, "%04x", HR_USB_PID_VENDOR);
  std::string s;
  s += "P: " + std::string(kSysPath) + "\n";
  s += "N: bus/usb/001/003\n";
  s += "E: DEVNAME=/dev/bus/usb/001/003\nE: DEVTYPE=usb_device\nE: DRIVER=usb\n";
  s += "E: PRODUCT=" + std::string(ids) + "\nE: BUSNUM=001\nE: DEVNUM=003\n";
  s += "E: MAJOR=189\nE: MINOR=2\nE: SUBSYSTEM=usb\n";
  s += "A: busnum=1\\n\nA: devnum=3\\n\nA: speed=12\\n\nA: bConfigurationValue=1\\n\n";
  s += "A: bNumConfigurations=1\\n\nA: idVendor=" + std::string(vid) + "\\n\nA: idProduct=" +
       pid + "\\n\nA: dev=189:2\\n\nA: serial=" + std::string(d.serial) + "\\n\n";
  s += "H: descriptors=" + Hex(descriptors.empty() ? Descriptors() : descriptors) + "\n";
  return s;
}

gboolean OnIoctl(UMockdevIoctlBase*, UMockdevIoctlClient* client, gpointer self) {
  return static_cast<EmulatedUsbRig*>(self)->HandleIoctl(client) ? TRUE : FALSE;
}

usbdevfs_urb* UrbOf(UMockdevIoctlData* d) { return reinterpret_cast<usbdevfs_urb*>(d->data); }

// USB string descriptor (UTF-16LE) of ASCII text.
std::vector<std::uint8_t> StringDescriptor(const std::string& text) {
  std::vector<std::uint8_t> out = {static_cast<std::uint8_t>(2 + 2 * text.size()), 3};
  for (char c : text) {
    out.push_back(static_cast<std::uint8_t>(c));
    out.push_back(0);
  }
  return out;
}

}  // namespace

void EmulatedUsbRig::SetFirmwareFactory(FirmwareFactory factory) { Factory() = std::move(factory); }

EmulatedUsbRig::EmulatedUsbRig(hr_description_report description, EmulatedPlant plant)
    : description_(description), plant_(std::move(plant)) {
  if (Factory()) firmware_ = Factory()(description_, plant_);
  if (firmware_) {
    std::uint8_t d[HR_REPORT_SIZE];
    if (!firmware_->Description(d) ||
        hr_decode_description(d, HR_REPORT_SIZE, &description_) != HR_OK) {
      throw std::invalid_argument("emulated usb rig: the firmware's DESCRIPTION is invalid");
    }
  } else if (!plant_.step) {
    throw std::invalid_argument("emulated usb rig: the plant needs a step");
  }
  if (hr_fw_init(&fw_, &description_) != HR_OK) {
    throw std::invalid_argument("emulated usb rig: the description report is invalid");
  }
  testbed_ = umockdev_testbed_new();
  if (!umockdev_in_mock_environment()) {
    g_object_unref(testbed_);
    throw std::runtime_error(
        "emulated usb rig: not running under umockdev-wrapper (run this test through ctest)");
  }
  GError* error = nullptr;
  if (!umockdev_testbed_add_from_string(testbed_, DeviceDescription(description_, firmware_ ? firmware_->descriptors() : std::vector<std::uint8_t>{}).c_str(),
                                        &error)) {
    const std::string why = error ? error->message : "?";
    g_clear_error(&error);
    g_object_unref(testbed_);
    throw std::runtime_error("emulated usb rig: umockdev rejected the device: " + why);
  }
  syspath_ = std::string("/sys") + kSysPath;
  handler_ = umockdev_ioctl_base_new();
  g_signal_connect(handler_, "handle-ioctl", G_CALLBACK(OnIoctl), this);
  if (!umockdev_testbed_attach_ioctl(testbed_, devnode_.c_str(), handler_, &error)) {
    const std::string why = error ? error->message : "?";
    g_clear_error(&error);
    g_object_unref(handler_);
    g_object_unref(testbed_);
    throw std::runtime_error("emulated usb rig: cannot attach the ioctl handler: " + why);
  }
}

EmulatedUsbRig::~EmulatedUsbRig() {
  GError* error = nullptr;
  umockdev_testbed_detach_ioctl(testbed_, devnode_.c_str(), &error);
  g_clear_error(&error);
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto* q : {&pending_in_, &completed_}) {
      for (Urb& u : *q) {
        g_object_unref(u.urb);
        if (u.buffer) g_object_unref(u.buffer);
      }
      q->clear();
    }
  }
  g_object_unref(handler_);
  g_object_unref(testbed_);
}

void EmulatedUsbRig::Start() {
  std::lock_guard<std::mutex> lock(mu_);
  if (firmware_) {
    firmware_->Open();
    EmulatedRigFirmware::Report r;
    if (firmware_->NextState(&r)) {
      ++stats_.states_sent;
      states_.emplace_back(r.begin(), r.end());
    }
    DeliverStates();
    return;
  }
  hr_fw_update_output(&fw_, 0, 0);
  std::vector<std::uint8_t> report(HR_REPORT_SIZE);
  if (hr_fw_make_state(&fw_, 0, plant_.initial_counts, 0, 0, report.data()) == HR_OK) {
    ++stats_.states_sent;
    states_.push_back(std::move(report));
  }
  DeliverStates();
}

void EmulatedUsbRig::Complete(Urb u, int status, int actual_length) {
  usbdevfs_urb* urb = UrbOf(u.urb);
  urb->status = status;
  urb->actual_length = actual_length;
  completed_.push_back(u);
}

// Caller holds mu_.
void EmulatedUsbRig::DeliverStates() {
  while (!states_.empty() && !pending_in_.empty()) {
    Urb u = pending_in_.front();
    pending_in_.pop_front();
    const std::vector<std::uint8_t>& s = states_.front();
    const int n = std::min<int>(UrbOf(u.urb)->buffer_length, static_cast<int>(s.size()));
    std::memcpy(u.buffer->data, s.data(), static_cast<std::size_t>(n));
    states_.pop_front();
    Complete(u, 0, n);
  }
}

// Caller holds mu_.
void EmulatedUsbRig::HandleControl(Urb u) {
  ++stats_.control_requests;
  std::uint8_t* b = u.buffer->data;
  const std::uint8_t request_type = b[0], request = b[1];
  const std::uint16_t value = static_cast<std::uint16_t>(b[2] | (b[3] << 8));
  const std::uint16_t length = static_cast<std::uint16_t>(b[6] | (b[7] << 8));
  std::vector<std::uint8_t> reply;
  bool stall = false;
  if (request_type == 0x80 && request == 6 && (value >> 8) == 3) {  // GET_DESCRIPTOR(string)
    switch (value & 0xFF) {
      case 0: reply = {4, 3, 0x09, 0x04}; break;  // English (US)
      case 1: reply = StringDescriptor(firmware_ ? firmware_->manufacturer() : "hapticrig"); break;
      case 2:
        reply = StringDescriptor(firmware_ ? firmware_->product()
                                           : "hapticrig haptic rig (emulated, vendor class)");
        break;
      case 3: reply = StringDescriptor(description_.serial); break;
      default: stall = true;
    }
  } else if (request_type == 0xC1 && request == HR_USB_REQUEST_GET_DESCRIPTION) {
    reply.resize(HR_REPORT_SIZE);
    if (firmware_) {
      stall = !firmware_->Description(reply.data());
    } else {
      hr_fw_make_description(&fw_, reply.data());
    }
  } else {
    stall = true;
  }
  if (stall) {
    Complete(u, -EPIPE, 0);
    return;
  }
  const int n = std::min<int>({static_cast<int>(reply.size()), static_cast<int>(length),
                               UrbOf(u.urb)->buffer_length - 8});
  std::memcpy(b + 8, reply.data(), static_cast<std::size_t>(n));
  Complete(u, 0, n);
}

// Caller holds mu_. A COMMAND steps the plant one period (lockstep).
void EmulatedUsbRig::HandleCommand(Urb u) {
  const int len = UrbOf(u.urb)->buffer_length;
  if (firmware_) {  // the device runs until it answers: its next STATE
    firmware_->Command(u.buffer->data, static_cast<std::size_t>(len));
    ++lockstep_k_;
    EmulatedRigFirmware::Report r;
    if (firmware_->NextState(&r)) {
      ++stats_.states_sent;
      states_.emplace_back(r.begin(), r.end());
    }
    Complete(u, 0, len);
    DeliverStates();
    return;
  }
  const std::uint64_t t_us = (lockstep_k_ + 1) * description_.report_period_us;
  hr_fw_on_command(&fw_, u.buffer->data, static_cast<std::size_t>(len), t_us);
  ++lockstep_k_;
  const std::int16_t units = hr_fw_update_output(&fw_, t_us, 0);
  const std::int32_t counts =
      plant_.step(units * static_cast<double>(description_.newtons_per_unit));
  std::vector<std::uint8_t> report(HR_REPORT_SIZE);
  if (hr_fw_make_state(&fw_, t_us, counts, 0, 0, report.data()) == HR_OK) {
    ++stats_.states_sent;
    states_.push_back(std::move(report));
  }
  Complete(u, 0, len);
  DeliverStates();
}

int EmulatedUsbRig::HandleIoctl(void* client_ptr) {
  auto* client = static_cast<UMockdevIoctlClient*>(client_ptr);
  const unsigned long request = umockdev_ioctl_client_get_request(client);
  UMockdevIoctlData* arg = umockdev_ioctl_client_get_arg(client);
  GError* error = nullptr;
  std::lock_guard<std::mutex> lock(mu_);
  if (request == USBDEVFS_SUBMITURB) {
    UMockdevIoctlData* urb_data = umockdev_ioctl_data_resolve(arg, 0, sizeof(usbdevfs_urb), &error);
    if (urb_data == nullptr) {
      g_clear_error(&error);
      umockdev_ioctl_client_complete(client, -1, EFAULT);
      return 1;
    }
    if (unplugged_) {
      g_object_unref(urb_data);
      umockdev_ioctl_client_complete(client, -1, ENODEV);
      return 1;
    }
    usbdevfs_urb* urb = UrbOf(urb_data);
    Urb u{urb_data, nullptr};
    if (urb->buffer_length > 0) {
      u.buffer = umockdev_ioctl_data_resolve(urb_data, offsetof(usbdevfs_urb, buffer),
                                             static_cast<gsize>(urb->buffer_length), &error);
      g_clear_error(&error);
    }
    ++stats_.urbs_submitted;
    if (u.buffer == nullptr) {
      Complete(u, -EINVAL, 0);
    } else if (urb->type == USBDEVFS_URB_TYPE_CONTROL) {
      HandleControl(u);
    } else if (urb->type == USBDEVFS_URB_TYPE_INTERRUPT &&
               urb->endpoint == HR_USB_EP_STATE_IN) {
      pending_in_.push_back(u);
      DeliverStates();
    } else if (urb->type == USBDEVFS_URB_TYPE_INTERRUPT &&
               urb->endpoint == HR_USB_EP_COMMAND_OUT) {
      HandleCommand(u);
    } else {
      Complete(u, -EPIPE, 0);
    }
    umockdev_ioctl_client_complete(client, 0, 0);
    return 1;
  }
  if (request == USBDEVFS_REAPURB || request == USBDEVFS_REAPURBNDELAY) {
    if (completed_.empty()) {
      umockdev_ioctl_client_complete(client, -1, unplugged_ ? ENODEV : EAGAIN);
      return 1;
    }
    UMockdevIoctlData* slot = umockdev_ioctl_data_resolve(arg, 0, sizeof(void*), &error);
    if (slot == nullptr) {
      g_clear_error(&error);
      umockdev_ioctl_client_complete(client, -1, EFAULT);
      return 1;
    }
    Urb u = completed_.front();
    completed_.pop_front();
    umockdev_ioctl_data_set_ptr(slot, 0, u.urb);
    ++stats_.urbs_reaped;
    umockdev_ioctl_client_complete(client, 0, 0);
    // set_ptr holds its own references; the flush above has been queued.
    g_object_unref(slot);
    g_object_unref(u.urb);
    if (u.buffer) g_object_unref(u.buffer);
    return 1;
  }
  if (request == USBDEVFS_DISCARDURB) {
    // The argument is the URB's address itself.
    gulong addr = 0;
    std::memcpy(&addr, arg->data, sizeof addr);
    for (auto it = pending_in_.begin(); it != pending_in_.end(); ++it) {
      if (it->urb->client_addr == addr) {
        Urb u = *it;
        pending_in_.erase(it);
        ++stats_.urbs_discarded;
        Complete(u, -ENOENT, 0);
        umockdev_ioctl_client_complete(client, 0, 0);
        return 1;
      }
    }
    umockdev_ioctl_client_complete(client, -1, EINVAL);  // already completed
    return 1;
  }
  if (request == USBDEVFS_GETDRIVER || request == USBDEVFS_IOCTL) {
    // A vendor-class interface has no kernel driver bound: nothing to detach.
    umockdev_ioctl_client_complete(client, -1, ENODATA);
    return 1;
  }
  if (request == USBDEVFS_CLAIMINTERFACE || request == USBDEVFS_RELEASEINTERFACE ||
      request == USBDEVFS_DISCONNECT_CLAIM) {
    umockdev_ioctl_client_complete(client, unplugged_ ? -1 : 0, unplugged_ ? ENODEV : 0);
    return 1;
  }
  return 0;  // capabilities and the rest: umockdev's stateless defaults
}

void EmulatedUsbRig::Unplug() {
  std::lock_guard<std::mutex> lock(mu_);
  if (unplugged_) return;
  unplugged_ = true;
  umockdev_testbed_remove_device(testbed_, syspath_.c_str());
  while (!pending_in_.empty()) {  // the kernel kills outstanding URBs
    Urb u = pending_in_.front();
    pending_in_.pop_front();
    Complete(u, -ESHUTDOWN, 0);
  }
}

EmulatedUsbRig::Stats EmulatedUsbRig::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  Stats s = stats_;
  if (firmware_) {
    const EmulatedRigFirmware::View v = firmware_->view();
    s.commands = v.commands;
    s.output_units = v.output_units;
    return s;
  }
  s.commands = fw_.command_rx.counters;
  s.output_units = fw_.output_units;
  return s;
}

}  // namespace hapticrig::testing
