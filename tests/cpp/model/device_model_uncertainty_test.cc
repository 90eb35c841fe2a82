// Tests of the "uncertainty" block of cpp/src/model/device_model.cc (issue #13): an
// identified model's joint parameter uncertainty survives the JSON round trip and a
// malformed block is refused naming the entry and the fix.
#include <string>

#include <gtest/gtest.h>

#include "hapticrig/model/device_model.h"

namespace hapticrig {
namespace {

nlohmann::json PhantomJson() {
  return DeviceModel::Load(std::string(HAPTICRIG_SOURCE_DIR) + "/calibration/phantom/model.json")
      .ToJson();
}

nlohmann::json Block() {
  return nlohmann::json::parse(R"({
    "parameters": ["m_kg", "b_Ns_per_m", "c_N", "td_s"],
    "mean": [0.094, 0.1, 0.11, 0.0],
    "std": [0.002, 0.005, 0.006, 0.0003],
    "covariance": [[4e-6, 5e-6, 0, 0], [5e-6, 2.5e-5, 0, 0], [0, 0, 3.6e-5, 0],
                   [0, 0, 0, 9e-8]],
    "method": "test", "trials": 2, "trial_estimates": [[0.093, 0.1, 0.11, 0.0]]})");
}

std::string ErrorOf(const nlohmann::json& j) {
  try {
    DeviceModel::FromJson(j, "m.json");
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(DeviceModelUncertaintyTest, BlockRoundTripsUnchangedAndIsAbsentWhenNotIdentified) {
  nlohmann::json j = PhantomJson();
  EXPECT_FALSE(j.contains("uncertainty"));  // a hand-written model's file is unchanged
  j["uncertainty"] = Block();
  const DeviceModel d = DeviceModel::FromJson(j, "m.json");
  EXPECT_EQ(d.uncertainty, Block());
  EXPECT_EQ(DeviceModel::FromJson(d.ToJson(), "again").uncertainty, Block());
}

TEST(DeviceModelUncertaintyTest, MalformedBlocksNameTheEntryAndTheFix) {
  nlohmann::json j = PhantomJson();
  j["uncertainty"] = Block();
  j["uncertainty"]["covariance"][0][1] = 1e-5;
  EXPECT_EQ(ErrorOf(j),
            "m.json: 'uncertainty.covariance' must be symmetric: [1][0] = 5e-06 but [0][1] = "
            "1e-05; re-run `hapticrig identify` or remove 'uncertainty'");
  j["uncertainty"] = Block();
  j["uncertainty"]["covariance"][2][2] = -1.0;
  EXPECT_NE(ErrorOf(j).find("'uncertainty.covariance'[2][2] is a variance, must be >= 0, got -1"),
            std::string::npos);
  j["uncertainty"] = Block();
  j["uncertainty"]["parameters"][3] = "k";
  EXPECT_NE(ErrorOf(j).find("'uncertainty.parameters' entry \"k\" is not one of"),
            std::string::npos);
  j["uncertainty"] = Block();
  j["uncertainty"]["std"] = {0.1, 0.2};
  EXPECT_NE(ErrorOf(j).find("'uncertainty.std' must be a list of 4 numbers (one per parameter)"),
            std::string::npos);
  j["uncertainty"] = Block();
  j["uncertainty"].erase("covariance");
  EXPECT_NE(ErrorOf(j).find("'uncertainty.covariance' is missing"), std::string::npos);
  j["uncertainty"] = "big";
  EXPECT_NE(ErrorOf(j).find("'uncertainty' must be an object, got \"big\""), std::string::npos);
}

}  // namespace
}  // namespace hapticrig
