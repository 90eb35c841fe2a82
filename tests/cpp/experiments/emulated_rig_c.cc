// A C interface to the emulated hidraw rig (tests/cpp/transport/emulated_hid_rig.h)
// so that a Python test running under umockdev-wrapper can put a lockstep rig
// on the testbed with ctypes and drive it through the real hidapi, the real
// `hid://` transport and the C++ real-time loop of the hapticrig._core module.
//
// The rig's plant is the simulator's Plant built from a device model file
// (m, b, c, Δ, T, t_d of the Fig. 2(a) model), so the encoder the host reads is
// the model's: the rig describes the model's Δ exactly (integer picometres per
// count) and its force limit; its command unit is 1 mN.
//
// Only for tests: the library is built by tests/cpp/experiments/CMakeLists.txt.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <memory>
#include <string>

#include "../transport/emulated_hid_rig.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/plant/plant.h"

namespace {

using hapticrig::testing::EmulatedHidRig;
using hapticrig::testing::EmulatedPlant;

struct Session {
  std::unique_ptr<hapticrig::Plant> plant;
  std::unique_ptr<EmulatedHidRig> rig;
};

void SetError(char* error, std::size_t error_len, const std::string& text) {
  if (error == nullptr || error_len == 0) return;
  std::snprintf(error, error_len, "%s", text.c_str());
}

// The rig's DESCRIPTION for a plant model: the rig's 1 mN command unit and 1 kHz
// reports, the model's Δ exactly (whole picometres per count) and its force limit
// (whole command units; a model without one keeps the rig's 8 N amplifier).
// `why` says what does not fit, else stays empty.
hr_description_report DescribeModel(const hapticrig::DeviceModel& model, std::string* why) {
  hr_description_report d = EmulatedHidRig::DefaultDescription();
  const double pm = std::round(model.delta_m * 1e12);
  if (!(pm >= 1.0 && pm <= 4294967295.0) || pm / 1e12 != model.delta_m) {
    *why = "the model's delta " + std::to_string(model.delta_m) +
           " m is not a whole number of picometres in (0, 4.29 mm]; the rig describes its "
           "encoder as integer picometres per count";
    return d;
  }
  d.picometres_per_count = static_cast<std::uint32_t>(pm);
  d.counts_per_m = static_cast<float>(1e12 / pm);
  if (model.max_force_N > 0.0) {
    const double units = model.max_force_N / hr_newtons_per_unit(&d);
    if (units != std::round(units) || units < 1.0 || units > HR_FORCE_UNITS_MAX) {
      *why = "the model's max_force_N " + std::to_string(model.max_force_N) +
             " N is not a whole number of the rig's 1 mN units up to 32.767 N";
      return d;
    }
    d.max_force_units = static_cast<std::uint16_t>(units);
  }
  return d;
}

}  // namespace

#define HR_EMU_EXPORT __attribute__((visibility("default")))

extern "C" {

/// Puts a lockstep rig on the umockdev testbed (/dev/hidraw0, hid://1209:4852/EMU0001)
/// whose plant is the model at `model_path`, starting at rest at x0_m [m].
/// Returns a handle, or null with the reason in `error`.
HR_EMU_EXPORT void* hr_emu_rig_create(const char* model_path, double x0_m, char* error,
                        std::size_t error_len) {
  try {
    const hapticrig::DeviceModel model = hapticrig::DeviceModel::Load(model_path);
    std::string why;
    const hr_description_report description = DescribeModel(model, &why);
    if (!why.empty()) {
      SetError(error, error_len, why);
      return nullptr;
    }
    auto s = std::make_unique<Session>();
    hapticrig::PlantParameters p = hapticrig::PlantParameters::FromModel(model);
    p.x0_m = x0_m;
    s->plant = std::make_unique<hapticrig::Plant>(p);
    hapticrig::Plant* plant = s->plant.get();
    EmulatedPlant e;
    e.initial_counts = static_cast<std::int32_t>(plant->encoder_counts());
    e.step = [plant](double force_N) {
      plant->SetCommand(force_N);
      plant->Advance();
      return static_cast<std::int32_t>(plant->encoder_counts());
    };
    EmulatedHidRig::Options o;
    o.clock = EmulatedHidRig::Clock::kLockstep;
    o.description = description;
    s->rig = std::make_unique<EmulatedHidRig>(o, std::move(e));
    return s.release();
  } catch (const std::exception& ex) {
    SetError(error, error_len, ex.what());
    return nullptr;
  }
}

/// Starts the device side: sends the first STATE report (call once the host is open).
HR_EMU_EXPORT void hr_emu_rig_start(void* handle) { static_cast<Session*>(handle)->rig->Start(); }

/// Plant steps the device side took (one per COMMAND received).
HR_EMU_EXPORT unsigned hr_emu_rig_ticks(void* handle) { return static_cast<Session*>(handle)->rig->stats().ticks; }

/// True position of the plant [m] (what the encoder quantizes).
HR_EMU_EXPORT double hr_emu_rig_position_m(void* handle) {
  return static_cast<Session*>(handle)->plant->position_m();
}

/// Removes the rig from the testbed and frees it.
HR_EMU_EXPORT void hr_emu_rig_destroy(void* handle) { delete static_cast<Session*>(handle); }

}  // extern "C"
