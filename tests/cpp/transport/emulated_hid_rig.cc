#include "emulated_hid_rig.h"

#include <fcntl.h>
#include <linux/hidraw.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <time.h>
#include <umockdev.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

namespace hapticrig::testing {
namespace {

constexpr const char* kUsbDevice = "/devices/pci0000:00/0000:00:14.0/usb1/1-3";

std::string Hex(const std::uint8_t* p, std::size_t n) {
  static const char* digits = "0123456789ABCDEF";
  std::string s;
  for (std::size_t i = 0; i < n; ++i) {
    s += digits[p[i] >> 4];
    s += digits[p[i] & 15];
  }
  return s;
}

// The sysfs tree the kernel creates for a full-speed USB HID device; only what
// hidapi's hidraw backend and libudev read.
std::string DeviceDescription(const EmulatedHidRig::Options& o) {
  char ids[64];
  std::snprintf(ids, sizeof ids, "%04X:%04X", HR_USB_VID, HR_USB_PID_HID);
  char hid_id[64];
  std::snprintf(hid_id, sizeof hid_id, "0003:%08X:%08X", HR_USB_VID, HR_USB_PID_HID);
  char vid[8], pid[8];
  std::snprintf(vid, sizeof vid, "%04x", HR_USB_VID);
  std::snprintf(pid, sizeof pid, "%04x", HR_USB_PID_HID);
  const std::string serial = o.description.serial;
  const std::string usb = kUsbDevice;
  const std::string itf = usb + "/1-3:1.0";
  const std::string hid = itf + "/0003:" + ids + ".0001";
  std::string d;
  d += "P: " + hid + "/hidraw/hidraw0\n";
  d += "N: hidraw0\nE: DEVNAME=/dev/hidraw0\nE: MAJOR=240\nE: MINOR=0\nE: SUBSYSTEM=hidraw\n";
  d += "A: dev=240:0\\n\nL: device=../../../0003:" + std::string(ids) + ".0001\n\n";
  d += "P: " + hid + "\n";
  d += "E: DRIVER=hid-generic\nE: HID_ID=" + std::string(hid_id) + "\n";
  d += "E: HID_NAME=" + o.manufacturer + " " + o.product + "\n";
  d += "E: HID_PHYS=usb-0000:00:14.0-3/input0\nE: HID_UNIQ=" + serial + "\n";
  d += "E: SUBSYSTEM=hid\n";
  d += "H: report_descriptor=" + Hex(hr_hid_report_descriptor, HR_HID_REPORT_DESCRIPTOR_SIZE) +
       "\n\n";
  d += "P: " + itf + "\n";
  d += "E: DEVTYPE=usb_interface\nE: DRIVER=usbhid\nE: PRODUCT=" + std::string(vid) + "/" +
       pid + "/100\nE: INTERFACE=3/0/0\nE: SUBSYSTEM=usb\n";
  d += "A: bInterfaceClass=03\\n\nA: bInterfaceNumber=00\\n\nA: bInterfaceProtocol=00\\n\n"
       "A: bInterfaceSubClass=00\\n\nA: bNumEndpoints=02\\n\n\n";
  d += "P: " + usb + "\n";
  d += "E: DEVTYPE=usb_device\nE: DRIVER=usb\nE: PRODUCT=" + std::string(vid) + "/" + pid +
       "/100\nE: BUSNUM=001\nE: DEVNUM=002\nE: SUBSYSTEM=usb\n";
  d += "A: idVendor=" + std::string(vid) + "\\n\nA: idProduct=" + pid + "\\n\n";
  d += "A: bcdDevice=0100\\n\nA: manufacturer=" + o.manufacturer + "\\n\nA: product=" +
       o.product + "\\n\nA: serial=" + serial + "\\n\nA: speed=12\\n\nA: busnum=1\\n\n"
       "A: devnum=2\\n\nA: bNumInterfaces= 1\\n\nA: bConfigurationValue=1\\n\n\n";
  return d;
}

EmulatedHidRig::FirmwareFactory& Factory() {
  static EmulatedHidRig::FirmwareFactory factory;
  return factory;
}

gboolean OnIoctl(UMockdevIoctlBase* /*handler*/, UMockdevIoctlClient* client, gpointer self) {
  return static_cast<EmulatedHidRig*>(self)->HandleIoctl(client) ? TRUE : FALSE;
}

}  // namespace

hr_description_report EmulatedHidRig::DefaultDescription() {
  hr_description_report d{};
  d.report_period_us = 1000;
  d.counts_per_m = 40000.0f;  // Δ = 25 µm
  d.newtons_per_unit = 0.001f;
  d.picometres_per_count = 25'000'000;  // the same two, exactly
  d.nanonewtons_per_unit = 1'000'000;
  d.max_force_units = 8000;   // 8 N
  std::strncpy(d.serial, "EMU0001", HR_SERIAL_LEN);
  d.firmware_major = 1;
  d.firmware_minor = 0;
  d.firmware_patch = 0;
  return d;
}

void EmulatedHidRig::Reseal(std::uint8_t* report) {
  const std::uint16_t crc = hr_crc16(report, HR_REPORT_SIZE - 2);
  report[HR_REPORT_SIZE - 2] = static_cast<std::uint8_t>(crc & 0xFF);
  report[HR_REPORT_SIZE - 1] = static_cast<std::uint8_t>(crc >> 8);
}

void EmulatedHidRig::SetFirmwareFactory(FirmwareFactory factory) { Factory() = std::move(factory); }

EmulatedHidRig::EmulatedHidRig(Options options, EmulatedPlant plant)
    : options_(std::move(options)), plant_(std::move(plant)) {
  if (!options_.firmware && Factory()) options_.firmware = Factory()(options_, plant_);
  if (options_.firmware) {
    std::uint8_t d[HR_REPORT_SIZE];
    if (!options_.firmware->Description(d) ||
        hr_decode_description(d, HR_REPORT_SIZE, &options_.description) != HR_OK) {
      throw std::invalid_argument("emulated rig: the firmware's DESCRIPTION report is invalid");
    }
  } else if (!plant_.step) {
    throw std::invalid_argument("emulated rig: the plant needs a step function");
  }
  if (hr_fw_init(&fw_, &options_.description) != HR_OK) {
    throw std::invalid_argument("emulated rig: the description report is invalid");
  }
  testbed_ = umockdev_testbed_new();
  // Only meaningful once a testbed exists ($UMOCKDEV_DIR set).
  if (!umockdev_in_mock_environment()) {
    g_object_unref(testbed_);
    throw std::runtime_error(
        "emulated rig: not running under umockdev-wrapper (run this test through ctest, or "
        "as `umockdev-wrapper PROGRAM`)");
  }
  GError* error = nullptr;
  const std::string desc = DeviceDescription(options_);
  if (!umockdev_testbed_add_from_string(testbed_, desc.c_str(), &error)) {
    const std::string why = error ? error->message : "?";
    g_clear_error(&error);
    g_object_unref(testbed_);
    throw std::runtime_error("emulated rig: umockdev rejected the device: " + why);
  }
  const std::string itf = std::string(kUsbDevice) + "/1-3:1.0";
  char ids[32];
  std::snprintf(ids, sizeof ids, "%04X:%04X", HR_USB_VID, HR_USB_PID_HID);
  syspath_ = itf + "/0003:" + ids + ".0001/hidraw/hidraw0";
  usb_syspath_ = std::string("/sys") + kUsbDevice;
  master_fd_ = umockdev_testbed_get_dev_fd(testbed_, devnode_.c_str());
  if (master_fd_ < 0) {
    g_object_unref(testbed_);
    throw std::runtime_error("emulated rig: umockdev gave no device-side fd for " + devnode_);
  }
  fcntl(master_fd_, F_SETFL, fcntl(master_fd_, F_GETFL) | O_NONBLOCK);
  if (const char* pts = ptsname(master_fd_)) {
    queue_fd_ = open(pts, O_RDONLY | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  }
  handler_ = umockdev_ioctl_base_new();
  g_signal_connect(handler_, "handle-ioctl", G_CALLBACK(OnIoctl), this);
  if (!umockdev_testbed_attach_ioctl(testbed_, devnode_.c_str(), handler_, &error)) {
    const std::string why = error ? error->message : "?";
    g_clear_error(&error);
    g_object_unref(handler_);
    g_object_unref(testbed_);
    throw std::runtime_error("emulated rig: cannot attach the ioctl handler: " + why);
  }
}

EmulatedHidRig::~EmulatedHidRig() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  GError* error = nullptr;
  umockdev_testbed_detach_ioctl(testbed_, devnode_.c_str(), &error);
  g_clear_error(&error);
  g_object_unref(handler_);
  g_object_unref(testbed_);
  if (queue_fd_ >= 0) close(queue_fd_);
}

int EmulatedHidRig::HandleIoctl(void* client_ptr) {
  auto* client = static_cast<UMockdevIoctlClient*>(client_ptr);
  const unsigned long request = umockdev_ioctl_client_get_request(client);
  UMockdevIoctlData* arg = umockdev_ioctl_client_get_arg(client);
  GError* error = nullptr;
  if (request == HIDIOCGRDESCSIZE) {
    UMockdevIoctlData* data = umockdev_ioctl_data_resolve(arg, 0, sizeof(int), &error);
    if (data == nullptr) {
      g_clear_error(&error);
      return 0;
    }
    const int size = static_cast<int>(HR_HID_REPORT_DESCRIPTOR_SIZE);
    std::memcpy(data->data, &size, sizeof size);
    umockdev_ioctl_client_complete(client, 0, 0);
    g_object_unref(data);  // the argument tree keeps its own reference until flushed
    return 1;
  }
  if (request == HIDIOCGRDESC) {
    UMockdevIoctlData* data =
        umockdev_ioctl_data_resolve(arg, 0, sizeof(hidraw_report_descriptor), &error);
    if (data == nullptr) {
      g_clear_error(&error);
      return 0;
    }
    auto* d = reinterpret_cast<hidraw_report_descriptor*>(data->data);
    if (d->size < HR_HID_REPORT_DESCRIPTOR_SIZE) {
      umockdev_ioctl_client_complete(client, -1, EINVAL);
    } else {
      std::memcpy(d->value, hr_hid_report_descriptor, HR_HID_REPORT_DESCRIPTOR_SIZE);
      d->size = HR_HID_REPORT_DESCRIPTOR_SIZE;
      umockdev_ioctl_client_complete(client, 0, 0);
    }
    g_object_unref(data);
    return 1;
  }
  if (request == HIDIOCGRAWINFO) {
    UMockdevIoctlData* data = umockdev_ioctl_data_resolve(arg, 0, sizeof(hidraw_devinfo), &error);
    if (data == nullptr) {
      g_clear_error(&error);
      return 0;
    }
    hidraw_devinfo info{};
    info.bustype = 3;  // BUS_USB
    info.vendor = static_cast<__s16>(HR_USB_VID);
    info.product = static_cast<__s16>(HR_USB_PID_HID);
    std::memcpy(data->data, &info, sizeof info);
    umockdev_ioctl_client_complete(client, 0, 0);
    g_object_unref(data);
    return 1;
  }
  const unsigned long size_mask = static_cast<unsigned long>(_IOC_SIZEMASK) << _IOC_SIZESHIFT;
  if ((request & ~size_mask) == (static_cast<unsigned long>(HIDIOCGFEATURE(0)) & ~size_mask)) {
    const std::size_t len = _IOC_SIZE(request);
    UMockdevIoctlData* data = umockdev_ioctl_data_resolve(arg, 0, len, &error);
    if (data == nullptr) {
      g_clear_error(&error);
      return 0;
    }
    std::uint8_t report[HR_REPORT_SIZE];
    bool gone = false;
    bool described = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      gone = unplugged_;
      described = options_.firmware ? options_.firmware->Description(report)
                                    : hr_fw_make_description(&fw_, report) == HR_OK;
      if (options_.description_filter) options_.description_filter(report);
    }
    if (gone) {
      umockdev_ioctl_client_complete(client, -1, ENODEV);
    } else if (!described) {
      umockdev_ioctl_client_complete(client, -1, ENODEV);
    } else if (len < 1 || data->data[0] != HR_REPORT_ID_DESCRIPTION) {
      umockdev_ioctl_client_complete(client, -1, EPIPE);  // what usbhid returns for a STALL
    } else {
      const std::size_t n = len < HR_REPORT_SIZE ? len : HR_REPORT_SIZE;
      std::memcpy(data->data, report, n);
      ++feature_reads_;
      umockdev_ioctl_client_complete(client, static_cast<long>(n), 0);
    }
    g_object_unref(data);
    return 1;
  }
  return 0;  // not ours: umockdev's defaults (e.g. termios ioctls on the pty)
}

void EmulatedHidRig::Start() {
  if (options_.firmware) {
    std::lock_guard<std::mutex> lock(mu_);
    options_.firmware->Open();
    EmulatedRigFirmware::Report r;
    if (options_.clock == Clock::kLockstep && options_.firmware->NextState(&r)) SendState(r.data());
  }
  if (options_.firmware && options_.clock == Clock::kLockstep) {
    thread_ = std::thread([this] { RunLockstep(); });
  } else if (options_.clock == Clock::kLockstep) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      std::uint8_t report[HR_REPORT_SIZE];
      hr_fw_update_output(&fw_, 0, estop_);
      if (hr_fw_make_state(&fw_, 0, plant_.initial_counts, 0, 0, report) == HR_OK) {
        SendState(report);
      }
    }
    thread_ = std::thread([this] { RunLockstep(); });
  } else {
    thread_ = std::thread([this] { RunFreeRunning(); });
  }
}

// `data` holds one or more whole reports when is_state; those that did not go
// out are counted not delivered.
void EmulatedHidRig::WriteToHost(const std::uint8_t* data, std::size_t n, bool is_state) {
  if (unplugged_) {
    if (is_state) stats_.states_not_delivered += static_cast<std::uint32_t>(n / HR_REPORT_SIZE);
    return;
  }
  int queued = 0;
  if (is_state && queue_fd_ >= 0 && ioctl(queue_fd_, FIONREAD, &queued) == 0) {
    // The node's queue (see the header): the oldest that fit go, newer ones are dropped.
    constexpr int kQueueBytes = 32 * static_cast<int>(HR_REPORT_SIZE);
    const std::size_t room =
        queued < kQueueBytes ? static_cast<std::size_t>(kQueueBytes - queued) : 0;
    const std::size_t fit = std::min(n, room / HR_REPORT_SIZE * HR_REPORT_SIZE);
    stats_.states_not_delivered += static_cast<std::uint32_t>((n - fit) / HR_REPORT_SIZE);
    n = fit;
    if (n == 0) return;
  }
  const ssize_t w = write(master_fd_, data, n);
  if (w != static_cast<ssize_t>(n) && is_state) {
    const std::size_t sent = w > 0 ? static_cast<std::size_t>(w) : 0;
    stats_.states_not_delivered +=
        static_cast<std::uint32_t>((n - sent + HR_REPORT_SIZE - 1) / HR_REPORT_SIZE);
  }
}

// Reads what the host wrote; each complete 64-byte frame is one COMMAND
// (hidraw write() of one output report). Caller holds mu_.
void EmulatedHidRig::HandleCommandBytes(std::uint64_t now_us) {
  for (;;) {
    if (unplugged_) return;
    const ssize_t r = read(master_fd_, frame_ + frame_have_, HR_REPORT_SIZE - frame_have_);
    if (r <= 0) return;
    frame_have_ += static_cast<std::size_t>(r);
    if (frame_have_ < HR_REPORT_SIZE) continue;
    frame_have_ = 0;
    if (options_.firmware) {
      options_.firmware->Command(frame_, HR_REPORT_SIZE);
      if (options_.clock == Clock::kLockstep) {
        hr_command_report c;
        if (options_.answer_only_when_read && state_sent_ &&
            hr_decode_command(frame_, HR_REPORT_SIZE, &c) == HR_OK &&
            c.echoed_device_sequence != last_state_sequence_) {
          ++stats_.commands_unanswered;
          continue;
        }
        // The device runs until it answers: its next STATE report.
        ++lockstep_k_;
        ++stats_.ticks;
        EmulatedRigFirmware::Report r;
        if (options_.firmware->NextState(&r)) SendState(r.data());
      }
    } else if (options_.clock == Clock::kLockstep) {
      // Lockstep time is the command count: COMMAND k arrives in period k+1.
      const std::uint64_t t_us = (lockstep_k_ + 1) * options_.description.report_period_us;
      hr_fw_on_command(&fw_, frame_, HR_REPORT_SIZE, t_us);
      ++lockstep_k_;
      StepAndSend(t_us);
    } else {
      hr_fw_on_command(&fw_, frame_, HR_REPORT_SIZE, now_us);
    }
  }
}

void EmulatedHidRig::StepAndSend(std::uint64_t now_us) {
  if (options_.firmware) {
    std::vector<EmulatedRigFirmware::Report> states;
    options_.firmware->RunPeriod(&states);
    ++stats_.ticks;
    for (auto& r : states) SendState(r.data());
    return;
  }
  const std::int16_t u = hr_fw_update_output(&fw_, now_us, estop_);
  const std::int32_t counts = plant_.step(u * hr_newtons_per_unit(&fw_.description));
  ++stats_.ticks;
  std::uint8_t report[HR_REPORT_SIZE];
  if (hr_fw_make_state(&fw_, now_us, counts, 0, 0, report) == HR_OK) SendState(report);
}

// One STATE report the firmware made, through the fault filter. Caller holds mu_.
void EmulatedHidRig::SendState(std::uint8_t* report) {
  const std::uint32_t k = stats_.states_sent++;
  hr_state_report made;
  if (hr_decode_state(report, HR_REPORT_SIZE, &made) == HR_OK) {
    state_sent_ = true;
    last_state_sequence_ = made.sequence;
  }
  const ReportFate fate =
      options_.report_filter ? options_.report_filter(k, report) : ReportFate::kSend;
  switch (fate) {
    case ReportFate::kDrop:
      ++stats_.states_dropped;
      return;
    case ReportFate::kHold: {
      ++stats_.states_held;
      std::array<std::uint8_t, HR_REPORT_SIZE> copy;
      std::memcpy(copy.data(), report, HR_REPORT_SIZE);
      held_.push_back(copy);
      return;
    }
    case ReportFate::kSend:
    case ReportFate::kSendTwice:
      break;
  }
  if (held_.empty() && fate == ReportFate::kSend) {
    WriteToHost(report, HR_REPORT_SIZE, true);
    return;
  }
  // The held-back reports, this one (twice for kSendTwice): one write, so the
  // host finds them queued together, as after a burst on the bus.
  std::vector<std::uint8_t> burst;
  burst.reserve((held_.size() + 2) * HR_REPORT_SIZE);
  for (const auto& h : held_) burst.insert(burst.end(), h.begin(), h.end());
  held_.clear();
  burst.insert(burst.end(), report, report + HR_REPORT_SIZE);
  if (fate == ReportFate::kSendTwice) {
    ++stats_.states_doubled;
    burst.insert(burst.end(), report, report + HR_REPORT_SIZE);
  }
  WriteToHost(burst.data(), burst.size(), true);
}

void EmulatedHidRig::RunLockstep() {
  while (!stop_) {
    pollfd p{master_fd_, POLLIN, 0};
    const int ready = poll(&p, 1, 10);
    std::lock_guard<std::mutex> lock(mu_);
    if (unplugged_) return;
    if (ready > 0 && (p.revents & POLLIN)) HandleCommandBytes(0);
  }
}

void EmulatedHidRig::RunFreeRunning() {
  const std::uint64_t period_ns = options_.description.report_period_us * 1000ull;
  timespec next{};
  clock_gettime(CLOCK_MONOTONIC, &next);
  // The device's clock is its timer: tick k is at k periods, as the MCU's
  // timer interrupt counts them, also when this thread runs late and catches
  // up (the plant advances one period per tick, so its samples stay stamped
  // with the time they describe).
  std::uint64_t tick = 0;
  while (!stop_) {
    next.tv_nsec += static_cast<long>(period_ns);
    while (next.tv_nsec >= 1000000000L) {
      next.tv_nsec -= 1000000000L;
      ++next.tv_sec;
    }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
    std::lock_guard<std::mutex> lock(mu_);
    const std::uint64_t now_us = ++tick * options_.description.report_period_us;
    HandleCommandBytes(now_us);
    StepAndSend(now_us);
  }
}

void EmulatedHidRig::Unplug() {
  std::lock_guard<std::mutex> lock(mu_);
  if (unplugged_) return;
  unplugged_ = true;
  umockdev_testbed_remove_device(testbed_, usb_syspath_.c_str());
  // Hang up the node: replacing the pty master with /dev/null drops the last
  // reference to the master, so the host side sees POLLHUP / EIO. The testbed
  // still owns the fd number and closes it at teardown.
  const int null_fd = open("/dev/null", O_RDWR | O_CLOEXEC);
  if (null_fd >= 0) {
    dup2(null_fd, master_fd_);
    close(null_fd);
  }
}

void EmulatedHidRig::InjectRaw(const std::vector<std::uint8_t>& bytes) {
  std::lock_guard<std::mutex> lock(mu_);
  WriteToHost(bytes.data(), bytes.size(), false);
}

void EmulatedHidRig::AdvanceUnattended(std::uint64_t duration_us) {
  if (options_.clock != Clock::kLockstep) {
    throw std::logic_error("emulated rig: AdvanceUnattended is for the lockstep clock");
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (options_.firmware) {
    options_.firmware->RunUnattended(duration_us);
    return;
  }
  const std::uint64_t t_us = lockstep_k_ * options_.description.report_period_us + duration_us;
  hr_fw_update_output(&fw_, t_us, estop_);
}

void EmulatedHidRig::SetEmergencyStop(bool active) {
  std::lock_guard<std::mutex> lock(mu_);
  estop_ = active;
  if (options_.firmware) options_.firmware->SetEmergencyStop(active);
}

EmulatedHidRig::Stats EmulatedHidRig::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  Stats s = stats_;
  s.commands = fw_.command_rx.counters;
  s.output_units = fw_.output_units;
  s.watchdog_tripped = fw_.watchdog_tripped != 0;
  s.feature_reads = feature_reads_;
  s.requested_units = fw_.requested_units;
  s.command_enabled = fw_.enabled != 0;
  s.last_host_sequence = fw_.last_host_sequence;
  if (options_.firmware) {
    const EmulatedRigFirmware::View v = options_.firmware->view();
    s.commands = v.commands;
    s.output_units = v.output_units;
    s.watchdog_tripped = v.watchdog_tripped;
    s.requested_units = v.requested_units;
    s.command_enabled = v.command_enabled;
    s.last_host_sequence = v.last_host_sequence;
  }
  return s;
}

}  // namespace hapticrig::testing
