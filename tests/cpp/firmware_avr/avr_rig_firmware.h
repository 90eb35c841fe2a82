#pragma once
/// @file
/// The compiled ATmega32u4 firmware on simavr (AvrRig) as the device side of
/// the umockdev-emulated hidraw rig (EmulatedHidRig::Options::firmware): what
/// the host writes to /dev/hidraw0 goes to the MCU's interrupt OUT endpoint,
/// what the MCU's interrupt IN endpoint gives goes back to the node, and the
/// DESCRIPTION feature ioctl is a GET_REPORT on endpoint 0.
#include <memory>
#include <string>

#include "avr_rig.h"
#include "emulated_hid_rig.h"
#include "emulated_rig_firmware.h"

namespace hapticrig::testing {

class AvrRigFirmware final : public EmulatedRigFirmware {
 public:
  /// A lockstep rig sends STATE 0 when started: start it once the host has
  /// the node open (a device-clocked host writes only after it has read).
  AvrRigFirmware(const DeviceModel& model, AvrRig::Options options)
      : rig_(model, std::move(options)) {}
  AvrRig& rig() { return rig_; }

  std::string manufacturer() const override { return rig_.identity().manufacturer; }
  std::string product() const override { return rig_.identity().product; }
  bool Description(std::uint8_t out[HR_REPORT_SIZE]) override { return rig_.ReadDescription(out); }
  std::vector<std::uint8_t> descriptors() const override {
    std::vector<std::uint8_t> d = rig_.identity().device_descriptor;
    const auto& c = rig_.identity().configuration;
    d.insert(d.end(), c.begin(), c.end());
    return d;
  }
  /// Nothing to do: the report the firmware queued in its IN endpoint when it
  /// was configured (STATE 0) is what the host's first poll takes, as on a
  /// real board.
  void Open() override {}
  void Command(const std::uint8_t* frame, std::size_t n) override { rig_.WriteCommand(frame, n); }
  bool NextState(Report* out) override { return rig_.RunUntilState(out, 5000); }
  void RunPeriod(std::vector<Report>* out) override { rig_.RunFor(1000, out); }
  void RunUnattended(std::uint64_t duration_us) override {
    rig_.RunUntilAfterLastCommand(duration_us);
  }
  void SetEmergencyStop(bool active) override { rig_.SetEmergencyStop(active); }
  View view() override {
    const AvrRig::FirmwareView f = rig_.firmware();
    View v;
    v.commands = f.commands;
    v.output_units = f.output_units;
    v.watchdog_tripped = f.watchdog_tripped;
    v.requested_units = f.requested_units;
    v.command_enabled = f.enabled;
    v.last_host_sequence = f.last_host_sequence;
    return v;
  }

 private:
  AvrRig rig_;
};

/// The device side for an EmulatedHidRig built on `plant`: the firmware ELF
/// on the emulated rigs' model, started where the plant starts (its initial
/// counts times delta); the sysfs strings become the firmware's.
inline std::shared_ptr<AvrRigFirmware> MakeAvrRigFirmware(const std::string& elf,
                                                          EmulatedHidRig::Options& options,
                                                          const EmulatedPlant& plant) {
  const DeviceModel model = EmulatedRigModel();
  AvrRig::Options o;
  o.elf_path = elf;
  o.x0_m = plant.initial_counts * model.delta_m;
  auto fw = std::make_shared<AvrRigFirmware>(model, o);
  options.manufacturer = fw->manufacturer();
  options.product = fw->product();
  return fw;
}

}  // namespace hapticrig::testing
