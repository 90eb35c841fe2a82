// Tests of cpp/src/model/device_model.cc
#include "hapticrig/model/device_model.h"

#include <cmath>
#include <cstdio>
#include <string>

#include <gtest/gtest.h>

namespace hapticrig {
namespace {

DeviceModel Phantom() {
  return DeviceModel::Load(std::string(HAPTICRIG_SOURCE_DIR) + "/calibration/phantom/model.json");
}

std::string ErrorOf(const DeviceModel& d) {
  try {
    d.Validate();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(DeviceModelTest, ShippedPhantomIsTableIvL2Fit) {
  const DeviceModel d = Phantom();
  EXPECT_DOUBLE_EQ(d.m_kg, 0.094);
  EXPECT_DOUBLE_EQ(d.b_Ns_per_m, 0.10);
  EXPECT_DOUBLE_EQ(d.c_N, 0.11);
  EXPECT_DOUBLE_EQ(d.delta_m, 52.5e-6);
  ASSERT_TRUE(d.m_std_kg.has_value());
  EXPECT_DOUBLE_EQ(*d.m_std_kg, 0.004);
  EXPECT_EQ(d.DelaySamples(), 0);
}

TEST(DeviceModelTest, JsonRoundTripIsExact) {
  DeviceModel d = Phantom();
  d.td_s = 0.005;
  d.provenance["note"] = "round trip";
  const std::string path = ::testing::TempDir() + "/model_roundtrip.json";
  d.Save(path);
  const DeviceModel e = DeviceModel::Load(path);
  EXPECT_EQ(e.ToJson(), d.ToJson());
  EXPECT_EQ(e.DelaySamples(), 5);
  std::remove(path.c_str());
}

TEST(DeviceModelTest, NegativeMassMessageNamesFieldValueAndUnit) {
  DeviceModel d = Phantom();
  d.m_kg = -0.2;
  EXPECT_EQ(ErrorOf(d), "mass m must be positive and finite, got -0.2 kg");
}

TEST(DeviceModelTest, NonFiniteAndNonPositiveFieldsAreRejected) {
  DeviceModel d = Phantom();
  d.T_s = 0.0;
  EXPECT_NE(ErrorOf(d).find("sample period T"), std::string::npos);
  d = Phantom();
  d.b_Ns_per_m = std::nan("");
  EXPECT_NE(ErrorOf(d).find("viscous damping b"), std::string::npos);
  d = Phantom();
  d.delta_m = -1e-6;
  EXPECT_NE(ErrorOf(d).find("quantization delta"), std::string::npos);
  d = Phantom();
  d.td_s = INFINITY;
  EXPECT_NE(ErrorOf(d).find("delay td"), std::string::npos);
}

TEST(DeviceModelTest, FractionalDelayIsRefusedWhereWholeSamplesAreNeeded) {
  DeviceModel d = Phantom();
  d.td_s = 0.0025;
  try {
    d.DelaySamples();
    FAIL() << "expected invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("td/T = 2.5"), std::string::npos) << e.what();
  }
}

TEST(DeviceModelTest, MissingFieldNamesFileAndField) {
  nlohmann::json j = Phantom().ToJson();
  j.erase("c_N");
  try {
    DeviceModel::FromJson(j, "bad.json");
    FAIL() << "expected invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("bad.json: missing field 'c_N'"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace hapticrig
