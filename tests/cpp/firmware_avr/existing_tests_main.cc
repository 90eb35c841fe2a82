// The existing emulated-rig tests (tests/cpp/transport/hid_emulated_session.cc,
// tests/cpp/loop/hid_emulated_faults.cc, tests/cpp/loop/hid_emulated_loop.cc),
// compiled unchanged into this program, with every EmulatedHidRig answered by
// the compiled ATmega32u4 firmware on simavr (built with serial EMU0001, the
// serial those tests address) instead of the firmware logic compiled for x86.
#include <gtest/gtest.h>

#include "avr_rig_firmware.h"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  hapticrig::testing::EmulatedHidRig::SetFirmwareFactory(
      [](hapticrig::testing::EmulatedHidRig::Options& options,
         const hapticrig::testing::EmulatedPlant& plant) {
        return hapticrig::testing::MakeAvrRigFirmware(HAPTICRIG_AVR_EMU_ELF, options, plant);
      });
  return RUN_ALL_TESTS();
}
