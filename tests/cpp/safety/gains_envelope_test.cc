// The C++ gains-envelope reader agrees with the Python one (envelope.py): the
// model hash is byte-for-byte Python's (canonical JSON with Python's float
// repr, SHA-256), every malformed field is refused naming it, and the gains
// check names the limit that was exceeded.
#include "hapticrig/safety/gains_envelope.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

namespace hapticrig {
namespace {

std::string Source(const std::string& rel) { return std::string(HAPTICRIG_SOURCE_DIR) + "/" + rel; }

nlohmann::json ReadJson(const std::string& rel) {
  std::ifstream in(Source(rel));
  return nlohmann::json::parse(in);
}

// The Python-written seed envelope (schema /1, example model, two regions).
nlohmann::json Example() { return ReadJson("tests/fuzz/envelope/corpus/example-gains.json"); }

std::string Refusal(const nlohmann::json& j) {
  try {
    GainsEnvelope::FromJson(j, "gains.json");
  } catch (const EnvelopeError& e) {
    return e.what();
  }
  return "(accepted)";
}

TEST(PythonFloatRepr, WritesFloatsAsPythonsReprDoes) {
  // Shortest round-trip digits; exponent form below 1e-4 and from 1e16 on,
  // with a sign and at least two exponent digits; ".0" on whole numbers.
  EXPECT_EQ(PythonFloatRepr(0.001), "0.001");
  EXPECT_EQ(PythonFloatRepr(0.0001), "0.0001");
  EXPECT_EQ(PythonFloatRepr(5e-05), "5e-05");
  EXPECT_EQ(PythonFloatRepr(2.5e-07), "2.5e-07");
  EXPECT_EQ(PythonFloatRepr(0.25), "0.25");
  EXPECT_EQ(PythonFloatRepr(3.0), "3.0");
  EXPECT_EQ(PythonFloatRepr(-0.0), "-0.0");
  EXPECT_EQ(PythonFloatRepr(0.1 + 0.2), "0.30000000000000004");
  EXPECT_EQ(PythonFloatRepr(1234567890123456.0), "1234567890123456.0");
  EXPECT_EQ(PythonFloatRepr(1e16), "1e+16");
  EXPECT_EQ(PythonFloatRepr(123456789012345678.0), "1.2345678901234568e+17");
  EXPECT_EQ(PythonFloatRepr(1e300), "1e+300");
  EXPECT_EQ(PythonFloatRepr(-1.5e-300), "-1.5e-300");
  EXPECT_EQ(PythonFloatRepr(5e-324), "5e-324");
}

TEST(ModelHash, IsPythonsHashOfEveryPythonWrittenEnvelope) {
  // The seed envelopes were written by hapticrig.envelope.build_envelope:
  // their model_hash is Python's SHA-256 of the canonical JSON.
  for (const char* f : {"tests/fuzz/envelope/corpus/example-gains.json",
                        "tests/fuzz/envelope/corpus/phantom-gains.json"}) {
    const nlohmann::json j = ReadJson(f);
    EXPECT_EQ(ModelHash(j["device_model"]), j["model_hash"].get<std::string>()) << f;
    EXPECT_EQ(ModelHash(DeviceModel::FromJson(j["device_model"])), j["model_hash"].get<std::string>())
        << f;
  }
  // SHA-256 itself: the FIPS 180-2 test vector "abc".
  EXPECT_EQ(Sha256Hex("abc"),
            "sha256:ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(GainsEnvelope, ReadsAPythonWrittenEnvelope) {
  const GainsEnvelope env = GainsEnvelope::Load(Source("tests/fuzz/envelope/corpus/phantom-gains.json"));
  EXPECT_EQ(env.schema, "hapticrig.gains_envelope/1");
  ASSERT_TRUE(env.device_serial.has_value());
  EXPECT_EQ(*env.device_serial, "SN-0042");
  ASSERT_EQ(env.regions.size(), 1u);
  EXPECT_EQ(env.regions[0].n, 2);
  EXPECT_DOUBLE_EQ(env.regions[0].K_high_N_per_m, 160.028373824611);
  EXPECT_EQ(env.model_name, "phantom");
}

TEST(GainsEnvelope, RefusesEachMalformedFieldNamingIt) {
  nlohmann::json j = Example();
  EXPECT_EQ(Refusal(j), "(accepted)");

  j = Example();
  j["schema"] = "hapticrig.gains_envelope/9";
  EXPECT_NE(Refusal(j).find("schema must be 'hapticrig.gains_envelope/2' (or the older "
                            "'hapticrig.gains_envelope/1'), got 'hapticrig.gains_envelope/9'"),
            std::string::npos);
  j = Example();
  j["device_model"]["m_kg"] = 0.3;  // edited without a new hash
  EXPECT_NE(Refusal(j).find("does not match its device_model"), std::string::npos);
  j = Example();
  j["device_model"]["m_kg"] = -1.0;
  EXPECT_NE(Refusal(j).find("device_model is not a valid device model"), std::string::npos);
  j = Example();
  j["device_model"]["max_force_N"] = nullptr;  // valid model, but float(None) has no hash
  EXPECT_NE(Refusal(j).find("a physical field is not a number"), std::string::npos);
  j = Example();
  j["device_serial"] = 42;
  EXPECT_NE(Refusal(j).find("'device_serial' must be a string, got 42"), std::string::npos);
  j = Example();
  j["model_file"] = {{"path", "m.json"}, {"hash", "md5:00"}};
  EXPECT_NE(Refusal(j).find("'model_file' must be"), std::string::npos);
  j = Example();
  j["regions"] = nlohmann::json::array();
  EXPECT_NE(Refusal(j).find("'regions' must be a non-empty list"), std::string::npos);
  j = Example();
  j["regions"][1]["n"] = 1.5;
  EXPECT_NE(Refusal(j).find("regions[1]: 'n' must be an integer >= 0, got 1.5"), std::string::npos);
  j = Example();
  j["regions"][0]["f0_Hz"] = {0.0, 10.0};
  EXPECT_NE(Refusal(j).find("regions[0]: 'f0_Hz' low end must be > 0, got [0.0, 10.0]"),
            std::string::npos);
  j = Example();
  j["regions"][0]["B_Ns_per_m"] = {2.0, 1.0};
  EXPECT_NE(Refusal(j).find("'B_Ns_per_m' must be [low, high] of finite numbers with low <= high"),
            std::string::npos);
  j = Example();
  j["regions"][0]["margin"] = 1.5;
  EXPECT_NE(Refusal(j).find("regions[0]: 'margin' must be a number in (0, 1], got 1.5"),
            std::string::npos);
  j = Example();
  j["regions"][0]["K_N_per_m"] = {0.0, 1000.0};  // above its own stability limit
  EXPECT_NE(Refusal(j).find("above the region's own predicted stability limit"), std::string::npos);
  j = Example();
  j["regions"][0]["name"] = nullptr;
  EXPECT_NE(Refusal(j).find("'name' must be a string, got None"), std::string::npos);
  // Strict JSON: no NaN literal, no byte-order mark, no number beyond a double.
  for (const std::string& text : {std::string("{\"schema\": NaN}"), std::string("\xEF\xBB\xBF{}"),
                                 std::string("{\"margin\": 1e999}"), std::string("{")}) {
    try {
      GainsEnvelope::Parse(text, "bad.json");
      ADD_FAILURE() << "accepted " << text;
    } catch (const EnvelopeError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("bad.json: not valid JSON", 0), 0u) << e.what();
    }
  }
}

TEST(GainsEnvelope, SchemaTwoNeedsTheLimitBasisAndCertifiedCells) {
  nlohmann::json j = Example();
  j["schema"] = "hapticrig.gains_envelope/2";
  EXPECT_NE(Refusal(j).find("'limit_basis' must be an object with 'method' one of"),
            std::string::npos);
  j["limit_basis"] = {{"method", "margin"}, {"margin", 0.8}};
  EXPECT_NE(Refusal(j).find("regions[0]: 'certification' must be an object"), std::string::npos);
  for (auto& r : j["regions"]) r["certification"] = {{"method", "monotone"}, {"tolerance_rel", 0.0}};
  EXPECT_EQ(Refusal(j), "(accepted)");
  // Confidence basis: every region needs its confident limit, and K must stay
  // within margin x min(nominal, confident limit).
  j["limit_basis"] = {{"method", "confidence"}, {"margin", 1.0}, {"confidence", 0.99},
                      {"uncertainty_method", "sampling"}};
  for (auto& r : j["regions"]) r["margin"] = 1.0;
  EXPECT_NE(Refusal(j).find("regions[0]: 'confident_limit_N_per_m' must be a finite stiffness"),
            std::string::npos);
  for (auto& r : j["regions"]) r["confident_limit_N_per_m"] = 100.0;
  EXPECT_NE(Refusal(j).find("above margin 1 x the region's limit at confidence 0.99 100 N/m"),
            std::string::npos);
  for (auto& r : j["regions"]) r["K_N_per_m"] = {0.0, 100.0};
  EXPECT_EQ(Refusal(j), "(accepted)");
  j["limit_basis"]["confidence"] = 1.0;
  EXPECT_NE(Refusal(j).find("limit_basis 'confidence' must be a probability in (0, 1), got 1.0"),
            std::string::npos);
}

TEST(CheckGains, NamesTheLimitEachGainExceeds) {
  const GainsEnvelope env = GainsEnvelope::FromJson(Example(), "gains.json");
  // Region 0: n = 1, f0 in [50, 100] Hz, B in [0, 5] Ns/m, K up to 114.42 N/m.
  EnvelopeCheck c = CheckGains(env, {100.0, 1.0, 75.0, 1});
  EXPECT_TRUE(c.inside);
  EXPECT_EQ(c.region, "n1-f0_50-100-B_0-5");
  c = CheckGains(env, {200.0, 1.0, 75.0, 1});
  EXPECT_FALSE(c.inside);
  ASSERT_EQ(c.violations.size(), 1u);
  EXPECT_EQ(c.violations[0],
            "K = 200 N/m exceeds the envelope's limit 114.422 N/m for region 'n1-f0_50-100-B_0-5' "
            "(n = 1, f0 = 75 Hz, B = 1 Ns/m) (margin 0.8 x predicted uncoupled stability (Eq. 22) "
            "limit 143.027 N/m)");
  c = CheckGains(env, {100.0, 1.0, 75.0, 2});
  EXPECT_EQ(c.violations.at(0), "n = 2 is outside the envelope: it allows n in [1, 3]");
  c = CheckGains(env, {100.0, 1.0, 300.0, 1});
  EXPECT_EQ(c.violations.at(0),
            "f0 = 300 Hz is outside the envelope for n = 1: allowed f0 in [50, 100] Hz");
  c = CheckGains(env, {100.0, 6.0, 75.0, 1});
  EXPECT_EQ(c.violations.at(0),
            "B = 6 Ns/m is outside the envelope for n = 1, f0 = 75 Hz: allowed B in [0, 5] Ns/m");
  EXPECT_TRUE(env.Allows({114.0, 0.0, 50.0, 1}));
  EXPECT_FALSE(env.Allows({115.0, 0.0, 50.0, 1}));
}

}  // namespace
}  // namespace hapticrig
