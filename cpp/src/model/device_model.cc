#include "hapticrig/model/device_model.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <utility>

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

bool PlantElements::any() const noexcept {
  return has_mode() || mode_zeta != 0.0 || mode_mass_ratio != 0.0 || has_amp_lag() ||
         c_static_N.has_value() || has_jitter();
}

void PlantElements::Validate(double c_N, double delta_m) const {
  if (!std::isfinite(mode_f_hz) || mode_f_hz < 0.0) {
    ThrowInvalid("mode_f_hz (structural mode frequency) must be non-negative and finite, got ",
                 mode_f_hz, " Hz; use 0 (or omit it) for a rigid device");
  }
  if (!std::isfinite(mode_zeta) || mode_zeta < 0.0) {
    ThrowInvalid("mode_zeta (structural mode damping ratio) must be non-negative and finite, got ",
                 mode_zeta);
  }
  if (has_mode()) {
    if (!(mode_mass_ratio > 0.0 && mode_mass_ratio < 1.0)) {
      ThrowInvalid("mode_mass_ratio (handle mass / total mass) must be in (0, 1) with a structural "
                   "mode (mode_f_hz = ", mode_f_hz, " Hz), got ", mode_mass_ratio,
                   "; e.g. 0.3 for a handle of 30 % of m");
    }
  } else if (mode_mass_ratio != 0.0 || mode_zeta != 0.0) {
    ThrowInvalid(mode_mass_ratio != 0.0 ? "mode_mass_ratio = " : "mode_zeta = ",
                 mode_mass_ratio != 0.0 ? mode_mass_ratio : mode_zeta,
                 " given without a structural mode; set mode_f_hz > 0 (the mode's frequency [Hz]) "
                 "or omit it");
  }
  if (!std::isfinite(amp_bw_hz) || amp_bw_hz < 0.0) {
    ThrowInvalid("amp_bw_hz (amplifier bandwidth) must be non-negative and finite, got ",
                 amp_bw_hz, " Hz; use 0 (or omit it) for no amplifier lag");
  }
  if (c_static_N) {
    if (!std::isfinite(*c_static_N) || *c_static_N < c_N) {
      ThrowInvalid("c_static (breakaway friction) must be finite and >= the Coulomb friction c = ",
                   c_N, " N, got ", *c_static_N, " N; set c_static >= c or omit it (c_static = c)");
    }
  }
  if (!std::isfinite(enc_jitter_counts) || enc_jitter_counts < 0.0) {
    ThrowInvalid("enc_jitter_counts (encoder noise sigma) must be non-negative and finite, got ",
                 enc_jitter_counts, " counts");
  }
  const std::pair<const std::optional<double>*, const char*> stds[] = {
      {&mode_f_std_hz, "mode_f_hz_std"}, {&mode_zeta_std, "mode_zeta_std"},
      {&mode_mass_ratio_std, "mode_mass_ratio_std"}, {&amp_bw_std_hz, "amp_bw_hz_std"},
      {&c_static_std_N, "c_static_std_N"}};
  for (const auto& [v, key] : stds) {
    if (*v && (!std::isfinite(**v) || **v < 0.0)) {
      ThrowInvalid(key, " (a standard deviation) must be non-negative and finite, got ", **v,
                   "; omit it when unknown");
    }
  }
  if (has_jitter() && !(delta_m > 0.0)) {
    ThrowInvalid("enc_jitter_counts = ", enc_jitter_counts,
                 " counts needs an encoder: set delta > 0 (the jitter is in counts of delta) or "
                 "omit enc_jitter_counts");
  }
}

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
  elements.Validate(c_N, delta_m);
  ValidateUncertainty();
}

// -- uncertainty block (issue #13) -------------------------------------------------------
void DeviceModel::ValidateUncertainty() const {
  if (uncertainty.is_null()) return;
  const char* fix = "; re-run `hapticrig identify` or remove 'uncertainty'";
  const auto& u = uncertainty;
  if (!u.is_object()) ThrowInvalid("'uncertainty' must be an object, got ", u.dump(), fix);
  if (!u.contains("parameters") || !u.at("parameters").is_array() ||
      u.at("parameters").empty()) {
    ThrowInvalid("'uncertainty.parameters' must be a non-empty list of parameter names", fix);
  }
  const auto& names = u.at("parameters");
  for (std::size_t i = 0; i < names.size(); ++i) {
    const auto& p = names[i];
    if (!p.is_string() || (p != "m_kg" && p != "b_Ns_per_m" && p != "c_N" && p != "td_s")) {
      ThrowInvalid("'uncertainty.parameters' entry ", p.dump(),
                   " is not one of \"m_kg\", \"b_Ns_per_m\", \"c_N\", \"td_s\"", fix);
    }
    for (std::size_t k = 0; k < i; ++k) {
      if (names[k] == p) ThrowInvalid("'uncertainty.parameters' names ", p.dump(), " twice", fix);
    }
  }
  const std::size_t d = names.size();
  auto vector_of = [&](const char* key, bool non_negative) {
    if (!u.contains(key)) return;
    const auto& v = u.at(key);
    if (!v.is_array() || v.size() != d) {
      ThrowInvalid("'uncertainty.", key, "' must be a list of ", d,
                   " numbers (one per parameter), got ", v.dump(), fix);
    }
    for (const auto& x : v) {
      const bool ok = x.is_number() && std::isfinite(x.get<double>()) &&
                      !(non_negative && x.get<double>() < 0);
      if (!ok) {
        ThrowInvalid("'uncertainty.", key, "' entry ", x.dump(), " must be a finite number",
                     non_negative ? " >= 0" : "", fix);
      }
    }
  };
  vector_of("mean", false);
  vector_of("std", true);
  if (!u.contains("covariance")) ThrowInvalid("'uncertainty.covariance' is missing", fix);
  const auto& cov = u.at("covariance");
  if (!cov.is_array() || cov.size() != d) {
    ThrowInvalid("'uncertainty.covariance' must be a ", d, " x ", d, " matrix, got ", cov.dump(),
                 fix);
  }
  for (std::size_t i = 0; i < d; ++i) {
    if (!cov[i].is_array() || cov[i].size() != d) {
      ThrowInvalid("'uncertainty.covariance' row ", i, " must have ", d, " numbers, got ",
                   cov[i].dump(), fix);
    }
    for (std::size_t k = 0; k < d; ++k) {
      if (!cov[i][k].is_number() || !std::isfinite(cov[i][k].get<double>())) {
        ThrowInvalid("'uncertainty.covariance'[", i, "][", k, "] must be a finite number, got ",
                     cov[i][k].dump(), fix);
      }
    }
  }
  for (std::size_t i = 0; i < d; ++i) {
    const double cii = cov[i][i].get<double>();
    if (cii < 0) {
      ThrowInvalid("'uncertainty.covariance'[", i, "][", i, "] is a variance, must be >= 0, got ",
                   cii, fix);
    }
    for (std::size_t k = 0; k < i; ++k) {
      const double a = cov[i][k].get<double>();
      const double b = cov[k][i].get<double>();
      if (std::abs(a - b) > 1e-9 * std::max({std::abs(a), std::abs(b), 1e-300})) {
        ThrowInvalid("'uncertainty.covariance' must be symmetric: [", i, "][", k, "] = ", a,
                     " but [", k, "][", i, "] = ", b, fix);
      }
    }
  }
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
  // Plant elements: written only when present, so a rigid model's file is unchanged.
  if (elements.has_mode()) {
    j["mode_f_hz"] = elements.mode_f_hz;
    j["mode_zeta"] = elements.mode_zeta;
    j["mode_mass_ratio"] = elements.mode_mass_ratio;
  }
  if (elements.has_amp_lag()) j["amp_bw_hz"] = elements.amp_bw_hz;
  if (elements.c_static_N) j["c_static_N"] = *elements.c_static_N;
  if (elements.has_jitter()) j["enc_jitter_counts"] = elements.enc_jitter_counts;
  if (!uncertainty.is_null()) j["uncertainty"] = uncertainty;  // only when identified
  // Identified elements' standard deviations (issue 14): written only when present.
  if (elements.mode_f_std_hz) j["mode_f_hz_std"] = *elements.mode_f_std_hz;
  if (elements.mode_zeta_std) j["mode_zeta_std"] = *elements.mode_zeta_std;
  if (elements.mode_mass_ratio_std) j["mode_mass_ratio_std"] = *elements.mode_mass_ratio_std;
  if (elements.amp_bw_std_hz) j["amp_bw_hz_std"] = *elements.amp_bw_std_hz;
  if (elements.c_static_std_N) j["c_static_std_N"] = *elements.c_static_std_N;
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
  d.elements.mode_f_hz = OptionalNumber(j, "mode_f_hz", source).value_or(0.0);
  d.elements.mode_zeta = OptionalNumber(j, "mode_zeta", source).value_or(0.0);
  d.elements.mode_mass_ratio = OptionalNumber(j, "mode_mass_ratio", source).value_or(0.0);
  d.elements.amp_bw_hz = OptionalNumber(j, "amp_bw_hz", source).value_or(0.0);
  d.elements.c_static_N = OptionalNumber(j, "c_static_N", source);
  d.elements.enc_jitter_counts = OptionalNumber(j, "enc_jitter_counts", source).value_or(0.0);
  d.elements.mode_f_std_hz = OptionalNumber(j, "mode_f_hz_std", source);
  d.elements.mode_zeta_std = OptionalNumber(j, "mode_zeta_std", source);
  d.elements.mode_mass_ratio_std = OptionalNumber(j, "mode_mass_ratio_std", source);
  d.elements.amp_bw_std_hz = OptionalNumber(j, "amp_bw_hz_std", source);
  d.elements.c_static_std_N = OptionalNumber(j, "c_static_std_N", source);
  if (j.contains("name") && j.at("name").is_string()) d.name = j.at("name").get<std::string>();
  if (j.contains("description") && j.at("description").is_string())
    d.description = j.at("description").get<std::string>();
  if (j.contains("provenance")) d.provenance = j.at("provenance");
  if (j.contains("uncertainty")) d.uncertainty = j.at("uncertainty");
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
