// The C interface of tests/cpp/experiments/emulated_rig_c.cc (hr_emu_rig_*),
// with the compiled ATmega32u4 firmware on simavr as the device side: a Python
// test under umockdev-wrapper loads it with ctypes and drives hid:// (the real
// hidapi, the hid:// transport and the C++ loop of hapticrig._core) against
// the binary. The plant at the MCU's pins is the model file's.
//
// Only for tests: built by tests/cpp/firmware_avr/CMakeLists.txt.
#include <cstdio>
#include <exception>
#include <memory>
#include <string>

#include "avr_rig_firmware.h"
#include "hapticrig/model/device_model.h"

namespace {

using hapticrig::testing::AvrRig;
using hapticrig::testing::AvrRigFirmware;
using hapticrig::testing::EmulatedHidRig;

struct Session {
  std::shared_ptr<AvrRigFirmware> firmware;
  std::unique_ptr<EmulatedHidRig> rig;
};

void SetError(char* error, std::size_t error_len, const std::string& text) {
  if (error == nullptr || error_len == 0) return;
  std::snprintf(error, error_len, "%s", text.c_str());
}

void* Create(const char* model_path, double x0_m, bool free_running, char* error,
             std::size_t error_len) {
  try {
    const hapticrig::DeviceModel model = hapticrig::DeviceModel::Load(model_path);
    AvrRig::Options o;
    o.elf_path = HAPTICRIG_AVR_EMU_ELF;
    o.x0_m = x0_m;
    auto s = std::make_unique<Session>();
    s->firmware = std::make_shared<AvrRigFirmware>(model, o);  // checks delta against the firmware
    EmulatedHidRig::Options ro;
    ro.clock = free_running ? EmulatedHidRig::Clock::kFreeRunning : EmulatedHidRig::Clock::kLockstep;
    ro.firmware = s->firmware;
    // A session of several loops on one opened device (identify's trials and
    // rests): the command each loop sends when it ends is not answered.
    ro.answer_only_when_read = true;
    ro.manufacturer = s->firmware->manufacturer();
    ro.product = s->firmware->product();
    s->rig = std::make_unique<EmulatedHidRig>(ro, hapticrig::testing::EmulatedPlant{});
    return s.release();
  } catch (const std::exception& ex) {
    SetError(error, error_len, ex.what());
    return nullptr;
  }
}

}  // namespace

#define HR_EMU_EXPORT __attribute__((visibility("default")))

extern "C" {

/// A lockstep rig (/dev/hidraw0, hid://1209:4852/EMU0001): the firmware runs
/// until it answers each COMMAND. Returns a handle, or null with the reason.
HR_EMU_EXPORT void* hr_emu_rig_create(const char* model_path, double x0_m, char* error,
                                      std::size_t error_len) {
  return Create(model_path, x0_m, false, error, error_len);
}

/// A free-running rig: a thread runs the simulated MCU 1 ms per 1 ms of wall
/// time, as a board on its own crystal.
HR_EMU_EXPORT void* hr_emu_rig_create_free_running(const char* model_path, double x0_m,
                                                   char* error, std::size_t error_len) {
  return Create(model_path, x0_m, true, error, error_len);
}

HR_EMU_EXPORT void hr_emu_rig_start(void* handle) { static_cast<Session*>(handle)->rig->Start(); }

HR_EMU_EXPORT unsigned hr_emu_rig_ticks(void* handle) {
  return static_cast<Session*>(handle)->rig->stats().ticks;
}

/// Commands delivered but not answered (EmulatedHidRig::Options::answer_only_when_read).
HR_EMU_EXPORT unsigned hr_emu_rig_commands_unanswered(void* handle) {
  return static_cast<Session*>(handle)->rig->stats().commands_unanswered;
}

HR_EMU_EXPORT double hr_emu_rig_position_m(void* handle) {
  return static_cast<Session*>(handle)->firmware->rig().plant().position_m();
}

/// Simulated-MCU figures: tick processing cycles (mean, max) and busy fraction.
HR_EMU_EXPORT void hr_emu_rig_cycles(void* handle, double* tick_mean, double* tick_max,
                                     double* busy) {
  const AvrRig::Metrics& m = static_cast<Session*>(handle)->firmware->rig().metrics();
  *tick_mean = m.ticks ? static_cast<double>(m.tick_cycles_sum) / m.ticks : 0.0;
  *tick_max = static_cast<double>(m.tick_cycles_max);
  *busy = m.run_cycles ? static_cast<double>(m.busy_cycles) / m.run_cycles : 0.0;
}

HR_EMU_EXPORT void hr_emu_rig_destroy(void* handle) { delete static_cast<Session*>(handle); }

}  // extern "C"
