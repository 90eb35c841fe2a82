#pragma once
/// @file
/// An emulated vendor-class rig (1209:4853) behind an emulated usbfs node, for
/// tests that run the real libusb library and the rig protocol end to end.
///
/// Built on umockdev (run under `umockdev-wrapper`): the testbed gets a USB
/// device whose sysfs `descriptors` attribute holds the device and
/// configuration descriptors (one vendor interface, interrupt IN 0x81 and
/// OUT 0x02, 64-byte packets, 1 ms interval) and the node
/// /dev/bus/usb/001/003. An ioctl handler plays the kernel's usbfs URB
/// interface: USBDEVFS_SUBMITURB queues a URB, USBDEVFS_REAPURB[NDELAY]
/// returns a completed one (EAGAIN if none), USBDEVFS_DISCARDURB cancels one
/// (status -ENOENT); claim/release succeed, GETDRIVER says no kernel driver
/// is bound; the rest (capabilities) is umockdev's built-in stateless handling.
///
/// The device side is the reference firmware logic (hr_fw_*) on a plant, in
/// lockstep: STATE 0 goes to the first IN URB; each COMMAND on the OUT
/// endpoint steps the plant one period and queues the next STATE. Control
/// transfers answer GET_DESCRIPTOR(string) and the vendor GET_DESCRIPTION
/// request. With a device side installed by SetFirmwareFactory (the
/// compiled vendor-class firmware on simavr, tests/cpp/firmware_avr), the
/// sysfs descriptors and strings are the ones it enumerated with, the
/// DESCRIPTION is its answer to the vendor request, and each COMMAND goes to
/// its OUT endpoint and is answered by its next STATE. Unplug() removes the device from sysfs, completes pending URBs
/// with -ESHUTDOWN and fails later submissions with ENODEV, as the kernel
/// does on disconnect.
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "emulated_hid_rig.h"  // EmulatedPlant
#include "emulated_rig_firmware.h"
#include "hapticrig_firmware.h"

typedef struct _UMockdevTestbed UMockdevTestbed;
typedef struct _UMockdevIoctlBase UMockdevIoctlBase;
typedef struct _UMockdevIoctlData UMockdevIoctlData;

namespace hapticrig::testing {

class EmulatedUsbRig {
 public:
  struct Stats {
    std::uint32_t states_sent = 0;
    hr_counters commands{};
    std::int16_t output_units = 0;
    std::uint32_t urbs_submitted = 0;
    std::uint32_t urbs_reaped = 0;
    std::uint32_t urbs_discarded = 0;
    std::uint32_t control_requests = 0;
  };

  /// Makes the device side for rigs constructed from here on (a test main
  /// that runs these tests against another device side, e.g. the compiled
  /// vendor-class firmware on simavr, installs it): it may change the
  /// description (the firmware's own replaces it); empty: the portable logic.
  using FirmwareFactory = std::function<std::shared_ptr<EmulatedRigFirmware>(
      const hr_description_report& description, const EmulatedPlant& plant)>;
  static void SetFirmwareFactory(FirmwareFactory factory);

  EmulatedUsbRig(hr_description_report description, EmulatedPlant plant);
  ~EmulatedUsbRig();
  EmulatedUsbRig(const EmulatedUsbRig&) = delete;
  EmulatedUsbRig& operator=(const EmulatedUsbRig&) = delete;

  /// Queues STATE 0 (the plant's initial counts) for the first IN URB.
  void Start();
  void Unplug();
  Stats stats() const;

  /// The ioctl handler's entry (umockdev worker thread).
  int HandleIoctl(void* client);

 private:
  struct Urb {
    UMockdevIoctlData* urb = nullptr;     // the client's struct usbdevfs_urb
    UMockdevIoctlData* buffer = nullptr;  // its data buffer
  };
  void Complete(Urb u, int status, int actual_length);
  void DeliverStates();
  void HandleControl(Urb u);
  void HandleCommand(Urb u);

  hr_description_report description_;
  EmulatedPlant plant_;
  std::shared_ptr<EmulatedRigFirmware> firmware_;  // null: the portable logic on plant_
  UMockdevTestbed* testbed_ = nullptr;
  UMockdevIoctlBase* handler_ = nullptr;
  std::string devnode_ = "/dev/bus/usb/001/003";
  std::string syspath_;
  mutable std::mutex mu_;
  hr_fw fw_{};
  Stats stats_{};
  bool unplugged_ = false;
  std::uint64_t lockstep_k_ = 0;
  std::deque<Urb> pending_in_;
  std::deque<Urb> completed_;
  std::deque<std::vector<std::uint8_t>> states_;  // produced, waiting for an IN URB
};

}  // namespace hapticrig::testing
