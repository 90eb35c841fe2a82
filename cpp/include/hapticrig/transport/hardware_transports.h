#pragma once
/// @file
/// Registers the hardware transports with the device factory
/// (device/device_factory.h):
///   hid://VID:PID[/SERIAL][?read_timeout_ms=5&watchdog_ms=50]   -> HidDevice
///   usb://VID:PID[/SERIAL][?read_timeout_ms=5&watchdog_ms=50]   -> UsbDevice
/// Call once from always-linked code (the pybind11 init, a test, a main);
/// calling it again is harmless.
#include <string>
#include <vector>

#include "hapticrig/device/device.h"

namespace hapticrig {

void RegisterHardwareTransports();

/// One attached rig for `hapticrig devices`: what enumeration found plus, if
/// the rig could be opened, its DESCRIPTION report.
struct AttachedRig {
  DeviceInfo info;     ///< uri, kind, serial; description fields if opened
  std::string path;    ///< /dev/hidrawN or "usb bus B address A"
  std::string error;   ///< why it could not be opened/described ("" if it could)
};

/// Rigs attached now on both transports (HID 1209:4852, vendor 1209:4853).
/// A transport that cannot be used at all (no usbfs, hidapi failure) adds
/// its reason to `problems` instead of throwing.
std::vector<AttachedRig> ListAttachedRigs(std::vector<std::string>* problems);

}  // namespace hapticrig
