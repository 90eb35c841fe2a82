// libFuzzer target for the device model file reader, DeviceModel::Load
// (calibration/NAME/model.json and every --model FILE). Invariants:
//  - any bytes either load or throw std::invalid_argument whose message starts
//    with the file's path (no other exception, no crash, no sanitizer report);
//  - a model that loads is valid (Validate() does not throw) and survives
//    ToJson -> FromJson unchanged in every physical field.
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "../fuzz_check.h"
#include "hapticrig/model/device_model.h"

namespace {

bool Same(double a, double b) { return a == b || (std::isnan(a) && std::isnan(b)); }

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using hapticrig::DeviceModel;
  using hapticrig::fuzz::Check;
  const std::string& path = hapticrig::fuzz::WriteScratch(data, size, "-model.json");
  DeviceModel m;
  try {
    m = DeviceModel::Load(path);
  } catch (const std::invalid_argument& e) {
    Check(std::string(e.what()).rfind(path, 0) == 0 ||
              hapticrig::fuzz::Names(e.what(), "'" + path + "'"),
          "a model-file error does not name the file");
    return 0;
  }
  m.Validate();
  const DeviceModel again = DeviceModel::FromJson(m.ToJson(), "round trip");
  Check(Same(again.m_kg, m.m_kg) && Same(again.b_Ns_per_m, m.b_Ns_per_m) &&
            Same(again.c_N, m.c_N) && Same(again.delta_m, m.delta_m) &&
            Same(again.T_s, m.T_s) && Same(again.td_s, m.td_s) &&
            Same(again.max_force_N, m.max_force_N) && again.name == m.name &&
            again.m_std_kg == m.m_std_kg && again.b_std_Ns_per_m == m.b_std_Ns_per_m &&
            again.c_std_N == m.c_std_N,
        "ToJson -> FromJson changed the model");
  return 0;
}
