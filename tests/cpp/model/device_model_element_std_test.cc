// Identified element parameters' standard deviations in the model file
// (issue 14): written only when present, read back, and validated.
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "hapticrig/model/device_model.h"

namespace hapticrig {
namespace {

DeviceModel Moded() {
  DeviceModel d;
  d.m_kg = 0.094;
  d.b_Ns_per_m = 0.1;
  d.c_N = 0.11;
  d.delta_m = 5.25e-5;
  d.elements.mode_f_hz = 80.0;
  d.elements.mode_zeta = 0.05;
  d.elements.mode_mass_ratio = 0.3;
  return d;
}

TEST(DeviceModelElementStd, RoundTripsAndIsAbsentWhenNotIdentified) {
  DeviceModel d = Moded();
  EXPECT_FALSE(d.ToJson().contains("mode_f_hz_std"));
  d.elements.mode_f_std_hz = 0.4;
  d.elements.mode_mass_ratio_std = 0.01;
  const nlohmann::json j = d.ToJson();
  EXPECT_EQ(j.at("mode_f_hz_std"), 0.4);
  EXPECT_EQ(j.at("mode_mass_ratio_std"), 0.01);
  EXPECT_FALSE(j.contains("amp_bw_hz_std"));
  const DeviceModel back = DeviceModel::FromJson(j);
  EXPECT_EQ(*back.elements.mode_f_std_hz, 0.4);
  EXPECT_EQ(*back.elements.mode_mass_ratio_std, 0.01);
  EXPECT_FALSE(back.elements.amp_bw_std_hz.has_value());
}

TEST(DeviceModelElementStd, NegativeSigmaIsRefusedByName) {
  nlohmann::json j = Moded().ToJson();
  j["mode_zeta_std"] = -0.1;
  try {
    DeviceModel::FromJson(j, "m.json");
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("mode_zeta_std (a standard deviation) must be non-negative"),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace hapticrig
