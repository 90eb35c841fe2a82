#include "hapticrig/model/device_model.h"

#include <cmath>
#include <filesystem>
#include <fstream>

#include "hapticrig/common/check.h"

namespace hapticrig {

namespace {
constexpr const char* kSchema = "hapticrig.device_model/1";

double RequireNumber(const nlohmann::json& j, const char* key, const std::string& source) {
  if (!j.contains(key)) {
    ThrowInvalid(source, ": missing field '", key, "' (a number); see calibration/phantom/model.json");
  }
  const auto& v = j.at(key);
  if (!v.is_number()) {
    ThrowInvalid(source, ": field '", key, "' must be a number, got ", v.dump());
  }
  return v.get<double>();
}

std::optional<double> OptionalNumber(const nlohmann::json& j, const char* key,
                                     const std::string& source) {
  if (!j.contains(key) || j.at(key).is_null()) return std::nullopt;
  if (!j.at(key).is_number()) {
    ThrowInvalid(source, ": field '", key, "' must be a number or null, got ", j.at(key).dump());
  }
  return j.at(key).get<double>();
}
}  // namespace

void DeviceModel::Validate() const {
  CheckPositive(m_kg, "mass m", "kg");
  CheckNonNegative(b_Ns_per_m, "viscous damping b", "Ns/m");
  CheckNonNegative(c_N, "Coulomb friction c", "N");
  CheckNonNegative(delta_m, "quantization delta", "m");
  CheckPositive(T_s, "sample period T", "s");
  CheckNonNegative(td_s, "delay td", "s");
  CheckNonNegative(max_force_N, "max_force", "N");
  if (m_std_kg) CheckNonNegative(*m_std_kg, "standard deviation of m", "kg");
  if (b_std_Ns_per_m) CheckNonNegative(*b_std_Ns_per_m, "standard deviation of b", "Ns/m");
  if (c_std_N) CheckNonNegative(*c_std_N, "standard deviation of c", "N");
}

int DeviceModel::DelaySamples() const {
  Validate();
  const double k = td_s / T_s;
  const double kr = std::round(k);
  if (std::abs(k - kr) > 1e-9 * std::max(1.0, k)) {
    ThrowInvalid("delay td = ", td_s, " s is not a whole number of samples of T = ", T_s,
                 " s (td/T = ", k, "); use td = ", kr * T_s, " s");
  }
  return static_cast<int>(kr);
}

nlohmann::json DeviceModel::ToJson() const {
  nlohmann::json j;
  j["schema"] = kSchema;
  j["name"] = name;
  j["description"] = description;
  j["m_kg"] = m_kg;
  j["b_Ns_per_m"] = b_Ns_per_m;
  j["c_N"] = c_N;
  j["delta_m"] = delta_m;
  j["T_s"] = T_s;
  j["td_s"] = td_s;
  j["max_force_N"] = max_force_N;
  j["m_std_kg"] = m_std_kg ? nlohmann::json(*m_std_kg) : nlohmann::json();
  j["b_std_Ns_per_m"] = b_std_Ns_per_m ? nlohmann::json(*b_std_Ns_per_m) : nlohmann::json();
  j["c_std_N"] = c_std_N ? nlohmann::json(*c_std_N) : nlohmann::json();
  j["provenance"] = provenance;
  return j;
}

DeviceModel DeviceModel::FromJson(const nlohmann::json& j, const std::string& source) {
  if (!j.is_object()) ThrowInvalid(source, ": a device model must be a JSON object");
  if (j.contains("schema") && j.at("schema") != kSchema) {
    ThrowInvalid(source, ": unknown schema ", j.at("schema").dump(), ", expected \"", kSchema, "\"");
  }
  DeviceModel d;
  d.m_kg = RequireNumber(j, "m_kg", source);
  d.b_Ns_per_m = RequireNumber(j, "b_Ns_per_m", source);
  d.c_N = RequireNumber(j, "c_N", source);
  d.delta_m = RequireNumber(j, "delta_m", source);
  d.T_s = RequireNumber(j, "T_s", source);
  d.td_s = RequireNumber(j, "td_s", source);
  d.max_force_N = OptionalNumber(j, "max_force_N", source).value_or(0.0);
  d.m_std_kg = OptionalNumber(j, "m_std_kg", source);
  d.b_std_Ns_per_m = OptionalNumber(j, "b_std_Ns_per_m", source);
  d.c_std_N = OptionalNumber(j, "c_std_N", source);
  if (j.contains("name") && j.at("name").is_string()) d.name = j.at("name").get<std::string>();
  if (j.contains("description") && j.at("description").is_string())
    d.description = j.at("description").get<std::string>();
  if (j.contains("provenance")) d.provenance = j.at("provenance");
  try {
    d.Validate();
  } catch (const std::invalid_argument& e) {
    ThrowInvalid(source, ": ", e.what());
  }
  return d;
}

DeviceModel DeviceModel::Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowInvalid("cannot open device model file '", path, "'");
  std::error_code ec;  // a directory opens, then throws std::ios_failure on read
  if (std::filesystem::is_directory(path, ec)) {
    ThrowInvalid("device model file '", path, "' is a directory; give a model.json file");
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {  // parse_error, out_of_range (1e999)
    // The parser quotes the bytes it read: keep the message valid UTF-8 / ASCII.
    std::string what = e.what();
    for (char& ch : what) {
      if (static_cast<unsigned char>(ch) >= 0x80 || static_cast<unsigned char>(ch) < 0x20) ch = '?';
    }
    ThrowInvalid(path, ": not valid JSON (", what, ")");
  }
  return FromJson(j, path);
}

void DeviceModel::Save(const std::string& path) const {
  Validate();
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) ThrowInvalid("cannot write device model file '", path, "'");
    out << ToJson().dump(2) << "\n";
    if (!out) ThrowInvalid("failed writing device model file '", path, "'");
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    ThrowInvalid("cannot move '", tmp, "' to '", path, "'");
  }
}

}  // namespace hapticrig
