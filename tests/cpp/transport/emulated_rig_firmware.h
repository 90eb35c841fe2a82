#pragma once
/// @file
/// The device side of the emulated hidraw or usbfs rig when it is not the
/// portable firmware logic (hr_fw) on an EmulatedPlant: e.g. the compiled
/// ATmega32u4 firmware on simavr with its plant at the pins
/// (tests/cpp/firmware_avr). EmulatedHidRig keeps the node, the ioctls, the
/// report queue and the fault filter (EmulatedUsbRig the URBs); this answers
/// for the firmware and its plant.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "hapticrig_protocol.h"

namespace hapticrig::testing {

class EmulatedRigFirmware {
 public:
  using Report = std::array<std::uint8_t, HR_REPORT_SIZE>;
  virtual ~EmulatedRigFirmware() = default;
  /// USB strings the device reports (for the emulated sysfs tree).
  virtual std::string manufacturer() const = 0;
  virtual std::string product() const = 0;
  /// The DESCRIPTION feature report; false if the device stalls the request.
  virtual bool Description(std::uint8_t out[HR_REPORT_SIZE]) = 0;
  /// The device descriptor followed by the configuration descriptor, as the
  /// device gave them when enumerated (the usbfs rig's sysfs `descriptors`,
  /// which libusb reads); empty: the emulated rig's own.
  virtual std::vector<std::uint8_t> descriptors() const { return {}; }
  /// The host opened the node (EmulatedHidRig::Start).
  virtual void Open() = 0;
  /// Bytes the host wrote (one output report) reach the device.
  virtual void Command(const std::uint8_t* frame, std::size_t n) = 0;
  /// Lockstep: runs until the device's next STATE report; false if none came.
  virtual bool NextState(Report* out) = 0;
  /// Free-running: runs one report period, appending the STATE reports sent.
  virtual void RunPeriod(std::vector<Report>* out) = 0;
  /// Nobody at the other end: runs until duration_us after the last command.
  virtual void RunUnattended(std::uint64_t duration_us) = 0;
  virtual void SetEmergencyStop(bool active) = 0;
  /// The firmware's state now.
  struct View {
    hr_counters commands{};
    std::int16_t output_units = 0;
    bool watchdog_tripped = false;
    std::int16_t requested_units = 0;
    bool command_enabled = false;
    std::uint32_t last_host_sequence = 0;
  };
  virtual View view() = 0;
};

}  // namespace hapticrig::testing
