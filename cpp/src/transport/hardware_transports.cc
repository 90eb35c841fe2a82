#include "hapticrig/transport/hardware_transports.h"

#include <memory>
#include <stdexcept>

#include "hapticrig/common/check.h"
#include "hapticrig/device/device_factory.h"
#include "hapticrig/transport/device_uri.h"
#include "hapticrig/transport/hid_device.h"
#include "hapticrig/transport/usb_device.h"

namespace hapticrig {
namespace {

// What a configured rig described about itself (its DESCRIPTION report), for a
// listing; its serial only where the bus gave none.
void CopyDescription(const DeviceInfo& from, DeviceInfo* to) {
  if (to->serial.empty()) to->serial = from.serial;
  to->firmware_version = from.firmware_version;
  to->delta_m = from.delta_m;
  to->counts_per_m = from.counts_per_m;
  to->max_force_N = from.max_force_N;
  to->force_resolution_N = from.force_resolution_N;
  to->period_s = from.period_s;
}

// Query keys shared by hid:// and usb://.
template <typename Options>
Options OptionsFromQuery(const DeviceUri& uri) {
  Options o;
  for (const auto& [key, value] : uri.query) {
    const double v = ParseUriNumber(key, value, uri.text);
    if (key == "read_timeout_ms") {
      if (v < 0 || v > 1000 || v != static_cast<int>(v)) {
        ThrowInvalid("device URI '", uri.text,
                     "': read_timeout_ms must be a whole number in [0, 1000], got ", value);
      }
      o.read_timeout_ms = static_cast<int>(v);
    } else if (key == "watchdog_ms") {
      if (v < HR_WATCHDOG_MS_MIN || v > HR_WATCHDOG_MS_MAX || v != static_cast<int>(v)) {
        ThrowInvalid("device URI '", uri.text, "': watchdog_ms must be a whole number in [",
                     HR_WATCHDOG_MS_MIN, ", ", HR_WATCHDOG_MS_MAX, "], got ", value);
      }
      o.watchdog_timeout_ms = static_cast<std::uint16_t>(v);
    } else {
      ThrowInvalid("device URI '", uri.text, "': unknown key '", key,
                   "'; accepted keys: read_timeout_ms, watchdog_ms");
    }
  }
  return o;
}

}  // namespace

void RegisterHardwareTransports() {
  RegisterTransport("hid", [](const DeviceUri& uri, const DeviceOpenOptions&) {
    return std::unique_ptr<Device>(
        new HidDevice("hid://" + uri.target, OptionsFromQuery<HidDeviceOptions>(uri)));
  });
  RegisterTransport("usb", [](const DeviceUri& uri, const DeviceOpenOptions&) {
    return std::unique_ptr<Device>(
        new UsbDevice("usb://" + uri.target, OptionsFromQuery<UsbDeviceOptions>(uri)));
  });
}

std::vector<AttachedRig> ListAttachedRigs(std::vector<std::string>* problems) {
  std::vector<AttachedRig> out;
  try {
    for (const HidRigEntry& e : EnumerateHidRigs()) {
      AttachedRig rig;
      rig.path = e.path;
      rig.info.uri = e.uri;
      rig.info.kind = "hid";
      rig.info.serial = e.serial;
      rig.info.name = e.manufacturer.empty() ? e.product : e.manufacturer + " " + e.product;
      try {
        auto dev = HidDevice::FromPath(e.path);
        dev->Configure();
        CopyDescription(dev->Info(), &rig.info);
        dev->Shutdown();
      } catch (const std::exception& ex) {
        rig.error = ex.what();
      }
      out.push_back(std::move(rig));
    }
  } catch (const std::exception& ex) {
    problems->push_back(ex.what());
  }
  try {
    for (const UsbRigEntry& e : EnumerateUsbRigs()) {
      AttachedRig rig;
      rig.path = "usb bus " + std::to_string(e.bus) + " address " + std::to_string(e.address);
      rig.info.uri = e.uri;
      rig.info.kind = "usb";
      rig.info.serial = e.serial;
      rig.info.name = e.product;
      rig.error = e.error;
      if (e.error.empty()) {
        try {
          UsbDevice dev(e.uri);
          dev.Configure();
          CopyDescription(dev.Info(), &rig.info);
          dev.Shutdown();
        } catch (const std::exception& ex) {
          rig.error = ex.what();
        }
      }
      out.push_back(std::move(rig));
    }
  } catch (const std::exception& ex) {
    problems->push_back(ex.what());
  }
  return out;
}

}  // namespace hapticrig
