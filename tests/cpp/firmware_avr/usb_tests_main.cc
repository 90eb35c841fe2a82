// The existing usb:// emulated-rig tests (tests/cpp/transport/usb_emulated_session.cc),
// compiled unchanged into this program, with every EmulatedUsbRig answered by
// the compiled vendor-class ATmega32u4 firmware (HAPTICRIG_AVR_USB_CLASS=vendor,
// 1209:4853, built with serial USB0001, the serial those tests address) on
// simavr instead of the firmware logic compiled for x86: libusb, the usbfs
// URB interface (umockdev) and the UsbDevice transport against the binary.
// The sysfs descriptors libusb reads are the ones the firmware enumerated with.
#include <gtest/gtest.h>

#include <memory>

#include "avr_rig_firmware.h"
#include "emulated_usb_rig.h"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  using hapticrig::testing::AvrRig;
  using hapticrig::testing::AvrRigFirmware;
  hapticrig::testing::EmulatedUsbRig::SetFirmwareFactory(
      [](const hr_description_report&, const hapticrig::testing::EmulatedPlant& plant) {
        const hapticrig::DeviceModel model = hapticrig::testing::EmulatedRigModel();
        AvrRig::Options o;
        o.elf_path = HAPTICRIG_AVR_VENDOR_ELF;
        o.x0_m = plant.initial_counts * model.delta_m;
        auto fw = std::make_shared<AvrRigFirmware>(model, o);
        if (!fw->rig().vendor_class()) {
          throw std::runtime_error("usb tests: " + std::string(HAPTICRIG_AVR_VENDOR_ELF) +
                                   " did not enumerate as 1209:4853 (build it with "
                                   "-DHAPTICRIG_AVR_USB_CLASS=vendor)");
        }
        return fw;
      });
  return RUN_ALL_TESTS();
}
