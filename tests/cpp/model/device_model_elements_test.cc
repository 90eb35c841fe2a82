// The optional plant-element keys of model.json (cpp/src/model/device_model.cc):
// absent keys leave a rigid model's file and fields exactly as before; present
// keys round-trip; bad values are refused naming the key, the value and the fix.
#include <string>

#include <gtest/gtest.h>

#include "hapticrig/model/device_model.h"

namespace hapticrig {
namespace {

nlohmann::json Rigid() {
  return nlohmann::json::parse(R"({"schema": "hapticrig.device_model/1", "name": "d",
    "m_kg": 0.094, "b_Ns_per_m": 0.1, "c_N": 0.11, "delta_m": 5.25e-5, "T_s": 0.001,
    "td_s": 0.0})");
}

TEST(DeviceModelElements, AbsentKeysAreTheRigidModelAndAreNotWritten) {
  const DeviceModel d = DeviceModel::FromJson(Rigid());
  EXPECT_FALSE(d.elements.any());
  EXPECT_EQ(d.elements.breakaway_N(d.c_N), 0.11);
  const auto j = d.ToJson();
  for (const char* key : {"mode_f_hz", "mode_zeta", "mode_mass_ratio", "amp_bw_hz", "c_static_N",
                          "enc_jitter_counts"}) {
    EXPECT_FALSE(j.contains(key)) << key;
  }
}

TEST(DeviceModelElements, PresentKeysRoundTrip) {
  auto j = Rigid();
  j["mode_f_hz"] = 85.0;
  j["mode_zeta"] = 0.04;
  j["mode_mass_ratio"] = 0.3;
  j["amp_bw_hz"] = 400.0;
  j["c_static_N"] = 0.15;
  j["enc_jitter_counts"] = 0.2;
  const DeviceModel d = DeviceModel::FromJson(j);
  EXPECT_TRUE(d.elements.has_mode());
  EXPECT_EQ(d.elements.mode_f_hz, 85.0);
  EXPECT_EQ(d.elements.mode_zeta, 0.04);
  EXPECT_EQ(d.elements.mode_mass_ratio, 0.3);
  EXPECT_EQ(d.elements.amp_bw_hz, 400.0);
  EXPECT_EQ(d.elements.breakaway_N(d.c_N), 0.15);
  EXPECT_EQ(d.elements.enc_jitter_counts, 0.2);
  const DeviceModel back = DeviceModel::FromJson(d.ToJson());
  EXPECT_EQ(back.ToJson(), d.ToJson());
}

TEST(DeviceModelElements, BadKeysNameTheFileTheValueAndTheFix) {
  const auto msg = [](const nlohmann::json& j) {
    try {
      DeviceModel::FromJson(j, "dev/model.json");
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  auto j = Rigid();
  j["mode_f_hz"] = 90.0;
  EXPECT_EQ(msg(j),
            "dev/model.json: mode_mass_ratio (handle mass / total mass) must be in (0, 1) with a "
            "structural mode (mode_f_hz = 90 Hz), got 0; e.g. 0.3 for a handle of 30 % of m");
  j = Rigid();
  j["mode_zeta"] = 0.05;
  EXPECT_EQ(msg(j),
            "dev/model.json: mode_zeta = 0.05 given without a structural mode; set mode_f_hz > 0 "
            "(the mode's frequency [Hz]) or omit it");
  j = Rigid();
  j["c_static_N"] = 0.1;
  EXPECT_EQ(msg(j),
            "dev/model.json: c_static (breakaway friction) must be finite and >= the Coulomb "
            "friction c = 0.11 N, got 0.1 N; set c_static >= c or omit it (c_static = c)");
  j = Rigid();
  j["amp_bw_hz"] = "fast";
  EXPECT_EQ(msg(j), "dev/model.json: field 'amp_bw_hz' must be a number or null, got \"fast\"");
}

}  // namespace
}  // namespace hapticrig
