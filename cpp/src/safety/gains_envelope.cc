#include "hapticrig/safety/gains_envelope.h"

#include <openssl/evp.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <sstream>
#include <tuple>

namespace hapticrig {

namespace {

constexpr double kLimitRtol = 1e-9;  // envelope.K_LIMIT_RTOL
constexpr const char* kPhysical[] = {"m_kg", "b_Ns_per_m", "c_N",        "delta_m",
                                     "T_s",  "td_s",       "max_force_N"};

[[noreturn]] void Fail(const std::string& message) { throw EnvelopeError(message); }

bool IsNumber(const nlohmann::json& v) { return v.is_number(); }  // never a bool in nlohmann

double Num(const nlohmann::json& v) { return v.get<double>(); }

// A JSON value as Python's repr() of what json.loads makes of it.
std::string PyRepr(const nlohmann::json& v) {
  switch (v.type()) {
    case nlohmann::json::value_t::null: return "None";
    case nlohmann::json::value_t::boolean: return v.get<bool>() ? "True" : "False";
    case nlohmann::json::value_t::number_integer: return std::to_string(v.get<std::int64_t>());
    case nlohmann::json::value_t::number_unsigned: return std::to_string(v.get<std::uint64_t>());
    case nlohmann::json::value_t::number_float: return PythonFloatRepr(v.get<double>());
    case nlohmann::json::value_t::string: {
      const std::string s = v.get<std::string>();
      const bool dq = s.find('\'') != std::string::npos && s.find('"') == std::string::npos;
      std::string out(1, dq ? '"' : '\'');
      for (const char c : s) {
        if (c == '\\') {
          out += "\\\\";
        } else if (c == (dq ? '"' : '\'')) {
          out += '\\';
          out += c;
        } else if (c == '\n') {
          out += "\\n";
        } else if (c == '\t') {
          out += "\\t";
        } else if (c == '\r') {
          out += "\\r";
        } else if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\x%02x", static_cast<unsigned char>(c));
          out += buf;
        } else {
          out += c;
        }
      }
      return out + (dq ? '"' : '\'');
    }
    case nlohmann::json::value_t::array: {
      std::string out = "[";
      for (std::size_t i = 0; i < v.size(); ++i) out += (i ? ", " : "") + PyRepr(v[i]);
      return out + "]";
    }
    case nlohmann::json::value_t::object: {
      std::string out = "{";
      bool first = true;
      for (auto it = v.begin(); it != v.end(); ++it) {
        out += (first ? "" : ", ") + PyRepr(nlohmann::json(it.key())) + ": " + PyRepr(it.value());
        first = false;
      }
      return out + "}";
    }
    default: return v.dump();
  }
}

// dict.get(key): the member, or null when absent (what Python's None is).
const nlohmann::json& Get(const nlohmann::json& obj, const char* key) {
  static const nlohmann::json kNull;
  const auto it = obj.find(key);
  return it == obj.end() ? kNull : *it;
}

std::string Fmt(double x) { return FormatG6(x); }

// envelope._interval: region[key] as a finite [low, high], floor <= low <= high
// (floor exclusive for f0_Hz).
std::pair<double, double> Interval(const nlohmann::json& region, const char* key,
                                   const std::string& where, double floor) {
  const nlohmann::json& value = Get(region, key);
  const bool ok = value.is_array() && value.size() == 2 && IsNumber(value[0]) &&
                  IsNumber(value[1]) && std::isfinite(Num(value[0])) &&
                  std::isfinite(Num(value[1])) && Num(value[0]) <= Num(value[1]);
  if (!ok) {
    Fail(where + ": '" + key + "' must be [low, high] of finite numbers with low <= high, got " +
         PyRepr(value));
  }
  const double low = Num(value[0]);
  const bool f0 = std::strcmp(key, "f0_Hz") == 0;
  if (low < floor || (f0 && low <= floor)) {
    Fail(where + ": '" + key + "' low end must be " + (f0 ? "> " : ">= ") + Fmt(floor) +
         ", got " + PyRepr(value));
  }
  return {low, Num(value[1])};
}

// envelope._stiffness
double Stiffness(const nlohmann::json& region, const char* key, const std::string& where) {
  const nlohmann::json& v = Get(region, key);
  if (!IsNumber(v) || !std::isfinite(Num(v)) || Num(v) < 0) {
    Fail(where + ": '" + key + "' must be a finite stiffness >= 0 [N/m], got " + PyRepr(v));
  }
  return Num(v);
}

bool InUnit(const nlohmann::json& v) { return IsNumber(v) && Num(v) > 0 && Num(v) <= 1; }

std::string SanitizedWhat(const std::exception& e) {
  std::string what = e.what();
  for (char& ch : what) {
    if (static_cast<unsigned char>(ch) >= 0x80 || static_cast<unsigned char>(ch) < 0x20) ch = '?';
  }
  return what;
}

std::string ModelMismatch(const GainsEnvelope& env, const nlohmann::json& dm) {
  std::string diffs;
  for (const char* k : kPhysical) {
    const nlohmann::json& a = Get(env.device_model_json, k);
    const nlohmann::json& b = Get(dm, k);
    const double x = a.is_null() ? 0.0 : Num(a), y = b.is_null() ? 0.0 : Num(b);
    if (x != y) diffs += (diffs.empty() ? "" : ", ") + std::string(k) + " " + Fmt(x) + " vs " + Fmt(y);
  }
  const nlohmann::json& name = Get(dm, "name");
  return "the envelope is for device model '" + env.model_name + "' (" +
         env.model_hash.substr(0, 19) + "), not the device's model '" +
         (name.is_string() ? name.get<std::string>() : std::string()) + "' (" +
         ModelHash(dm).substr(0, 19) + "): " + diffs + " (envelope vs device)";
}

}  // namespace

std::string FormatG6(double x) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.6g", x);
  return buf;
}

std::string Sha256Hex(const std::string& bytes) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), md, &len, EVP_sha256(), nullptr) != 1) {
    throw std::runtime_error("SHA-256 failed in OpenSSL's EVP_Digest");
  }
  static const char* kHex = "0123456789abcdef";
  std::string out = "sha256:";
  for (unsigned int i = 0; i < len; ++i) {
    out += kHex[md[i] >> 4];
    out += kHex[md[i] & 15];
  }
  return out;
}

std::string FileSha256(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::invalid_argument("cannot read file '" + path + "' to hash it");
  std::ostringstream ss;
  ss << in.rdbuf();
  return Sha256Hex(ss.str());
}

std::string PythonFloatRepr(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  if (x == 0.0) return std::signbit(x) ? "-0.0" : "0.0";
  // Shortest round-trip digits (as Python's repr, David Gay's mode 0).
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof(buf), x, std::chars_format::scientific);
  const std::string sci(buf, res.ptr);
  std::string sign, digits;
  std::size_t i = 0;
  if (sci[0] == '-') {
    sign = "-";
    i = 1;
  }
  const std::size_t e = sci.find('e');
  for (std::size_t j = i; j < e; ++j) {
    if (sci[j] != '.') digits += sci[j];
  }
  const int exp10 = std::stoi(sci.substr(e + 1));
  const int decpt = exp10 + 1;  // value = 0.d1d2... x 10^decpt
  const int nd = static_cast<int>(digits.size());
  if (decpt <= -4 || decpt > 16) {
    std::string out = sign + digits.substr(0, 1);
    if (nd > 1) out += "." + digits.substr(1);
    char ex[16];
    std::snprintf(ex, sizeof(ex), "e%c%02d", exp10 < 0 ? '-' : '+', std::abs(exp10));
    return out + ex;
  }
  if (decpt <= 0) return sign + "0." + std::string(-decpt, '0') + digits;
  if (decpt >= nd) return sign + digits + std::string(decpt - nd, '0') + ".0";
  return sign + digits.substr(0, decpt) + "." + digits.substr(decpt);
}

std::string ModelHash(const nlohmann::json& model) {
  // json.dumps(sort_keys=True, separators=(",", ":")) of {k: float(d.get(k, 0.0))}.
  std::vector<std::string> keys(std::begin(kPhysical), std::end(kPhysical));
  std::sort(keys.begin(), keys.end());
  std::string text = "{";
  for (const std::string& k : keys) {
    const auto it = model.find(k);
    double x = 0.0;
    if (it != model.end()) {
      if (it->is_boolean()) {
        x = it->get<bool>() ? 1.0 : 0.0;
      } else if (it->is_number()) {
        x = it->get<double>();
      } else {
        throw std::invalid_argument("float() argument must be a number, got " + PyRepr(*it) +
                                    " for '" + k + "'");
      }
    }
    std::string repr = PythonFloatRepr(x);
    if (repr == "inf") repr = "Infinity";
    if (repr == "-inf") repr = "-Infinity";
    if (repr == "nan") repr = "NaN";
    text += (text.size() > 1 ? ",\"" : "\"") + k + "\":" + repr;
  }
  return Sha256Hex(text + "}");
}

std::string ModelHash(const DeviceModel& m) {
  return ModelHash(nlohmann::json{{"m_kg", m.m_kg},   {"b_Ns_per_m", m.b_Ns_per_m},
                                  {"c_N", m.c_N},     {"delta_m", m.delta_m},
                                  {"T_s", m.T_s},     {"td_s", m.td_s},
                                  {"max_force_N", m.max_force_N}});
}

GainsEnvelope GainsEnvelope::Load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(path + ": cannot read the envelope file (" + std::strerror(errno) + ")");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) Fail(path + ": cannot read the envelope file (is it a directory?)");
  GainsEnvelope env = Parse(ss.str(), path);
  env.path = path;
  return env;
}

GainsEnvelope GainsEnvelope::Parse(const std::string& text, const std::string& source) {
  if (text.rfind("\xEF\xBB\xBF", 0) == 0) {
    Fail(source + ": not valid JSON: the file starts with a UTF-8 byte-order mark; save it "
                  "without one");
  }
  nlohmann::json data;
  try {
    data = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, out_of_range (1e999)
    Fail(source + ": not valid JSON: " + SanitizedWhat(e));
  }
  return FromJson(data, source);
}

GainsEnvelope GainsEnvelope::FromJson(const nlohmann::json& data, const std::string& path) {
  if (!data.is_object()) Fail(path + ": an envelope must be a JSON object");
  GainsEnvelope env;
  env.path = path;
  const nlohmann::json& schema = Get(data, "schema");
  if (schema != kSchema && schema != kSchemaV1) {
    Fail(path + ": schema must be '" + kSchema + "' (or the older '" + kSchemaV1 + "'), got " +
         PyRepr(schema));
  }
  env.schema = schema.get<std::string>();
  const bool v2 = env.schema == kSchema;
  if (v2) {
    const nlohmann::json& basis = Get(data, "limit_basis");
    const nlohmann::json& method = basis.is_object() ? Get(basis, "method") : basis;
    if (!basis.is_object() || (method != "margin" && method != "confidence")) {
      Fail(path + ": 'limit_basis' must be an object with 'method' one of ['margin', "
                  "'confidence'], got " + PyRepr(method));
    }
    if (!InUnit(Get(basis, "margin"))) {
      Fail(path + ": limit_basis 'margin' must be a number in (0, 1], got " +
           PyRepr(Get(basis, "margin")));
    }
    env.limit_basis = method.get<std::string>();
    if (env.limit_basis == "confidence") {
      const nlohmann::json& p = Get(basis, "confidence");
      if (!IsNumber(p) || !(Num(p) > 0 && Num(p) < 1)) {
        Fail(path + ": limit_basis 'confidence' must be a probability in (0, 1), got " +
             PyRepr(p));
      }
      env.confidence = Num(p);
      const nlohmann::json& um = Get(basis, "uncertainty_method");
      if (!um.is_string() || um.get<std::string>().empty()) {
        Fail(path + ": limit_basis 'uncertainty_method' must name the method, got " + PyRepr(um));
      }
    }
  }
  const nlohmann::json& dm = Get(data, "device_model");
  if (!dm.is_object()) Fail(path + ": 'device_model' must be the model dict");
  try {
    env.device_model = DeviceModel::FromJson(dm, "device_model");
  } catch (const std::invalid_argument& e) {
    Fail(path + ": device_model is not a valid device model: " + e.what());
  }
  env.device_model_json = dm;
  const nlohmann::json& name = Get(dm, "name");
  env.model_name = name.is_string() ? name.get<std::string>() : "";
  std::string expected;
  try {
    if (dm.contains("max_force_N") && dm.at("max_force_N").is_null()) {
      throw std::invalid_argument(
          "float() argument must be a string or a real number, not 'NoneType' for 'max_force_N'");
    }
    expected = ModelHash(dm);
  } catch (const std::invalid_argument& e) {
    Fail(path + ": device_model: a physical field is not a number (" + e.what() + ")");
  }
  if (Get(data, "model_hash") != expected) {
    Fail(path + ": model_hash " + PyRepr(Get(data, "model_hash")) +
         " does not match its device_model (" + expected +
         "); the file was edited or is corrupt");
  }
  env.model_hash = expected;
  const nlohmann::json& serial = Get(data, "device_serial");
  if (!serial.is_null() && !serial.is_string()) {
    Fail(path + ": 'device_serial' must be a string, got " + PyRepr(serial));
  }
  if (serial.is_string()) env.device_serial = serial.get<std::string>();
  const nlohmann::json& mf = Get(data, "model_file");
  if (!mf.is_null()) {
    const bool ok = mf.is_object() && Get(mf, "path").is_string() && Get(mf, "hash").is_string() &&
                    Get(mf, "hash").get<std::string>().rfind("sha256:", 0) == 0;
    if (!ok) {
      Fail(path + ": 'model_file' must be {\"path\": str, \"hash\": \"sha256:<hex>\"}, got " +
           PyRepr(mf));
    }
    env.model_file_path = mf["path"].get<std::string>();
    env.model_file_hash = mf["hash"].get<std::string>();
  }
  const nlohmann::json& criterion = Get(data, "criterion");
  // As Python's f"{envelope.get('criterion', 'stability')}" prints it.
  env.criterion = !data.contains("criterion") ? std::string("stability")
                  : criterion.is_string()      ? criterion.get<std::string>()
                                               : PyRepr(criterion);
  const nlohmann::json& regions = Get(data, "regions");
  if (!regions.is_array() || regions.empty()) Fail(path + ": 'regions' must be a non-empty list");
  for (std::size_t i = 0; i < regions.size(); ++i) {
    const nlohmann::json& r = regions[i];
    const std::string where = path + ": regions[" + std::to_string(i) + "]";
    if (!r.is_object()) Fail(where + " must be an object, got " + PyRepr(r));
    EnvelopeRegion out;
    const nlohmann::json& n = Get(r, "n");
    const bool n_ok = n.is_number_unsigned() || (n.is_number_integer() && n.get<std::int64_t>() >= 0);
    if (!n_ok) Fail(where + ": 'n' must be an integer >= 0, got " + PyRepr(n));
    // Orders beyond any law's (16) can match no gains; keep them out of int range trouble.
    const std::uint64_t n_value = n.get<std::uint64_t>();
    out.n = n_value > 1000000 ? 1000000 : static_cast<int>(n_value);
    std::tie(out.f0_low_Hz, out.f0_high_Hz) = Interval(r, "f0_Hz", where, 0.0);
    std::tie(out.B_low_Ns_per_m, out.B_high_Ns_per_m) = Interval(r, "B_Ns_per_m", where, 0.0);
    std::tie(out.K_low_N_per_m, out.K_high_N_per_m) = Interval(r, "K_N_per_m", where, 0.0);
    const double k_hi = out.K_high_N_per_m;
    const nlohmann::json& margin = r.contains("margin") ? r.at("margin") : Get(data, "margin");
    if (!InUnit(margin)) {
      Fail(where + ": 'margin' must be a number in (0, 1], got " + PyRepr(margin));
    }
    out.margin = Num(margin);
    const nlohmann::json& limit = Get(r, "stability_limit_N_per_m");
    if (v2) {
      double basis_limit = Stiffness(r, "stability_limit_N_per_m", where);
      out.stability_limit_N_per_m = basis_limit;
      const nlohmann::json& cert = Get(r, "certification");
      const nlohmann::json& method = cert.is_object() ? Get(cert, "method") : cert;
      if (!cert.is_object() || (method != "monotone" && method != "refined")) {
        Fail(where + ": 'certification' must be an object with 'method' one of ['monotone', "
                     "'refined'], got " + PyRepr(method));
      }
      const nlohmann::json& tol = Get(cert, "tolerance_rel");
      if (!IsNumber(tol) || !std::isfinite(Num(tol)) || Num(tol) < 0) {
        Fail(where + ": certification 'tolerance_rel' must be a finite number >= 0, got " +
             PyRepr(tol));
      }
      out.certification = method.get<std::string>();
      std::string what = "predicted stability limit";
      if (env.limit_basis == "confidence") {
        const double confident = Stiffness(r, "confident_limit_N_per_m", where);
        out.confident_limit_N_per_m = confident;
        if (confident < basis_limit) {
          basis_limit = confident;
          what = "limit at confidence " + Fmt(*env.confidence);
        }
      }
      const double allowed = out.margin * basis_limit;
      if (k_hi > std::min(basis_limit, allowed * (1 + kLimitRtol))) {
        Fail(where + ": 'K_N_per_m' allows up to " + Fmt(k_hi) + " N/m, above margin " +
             Fmt(out.margin) + " x the region's " + what + " " + Fmt(basis_limit) + " N/m = " +
             Fmt(allowed) + " N/m; rebuild the envelope with `hapticrig export-gains` instead "
             "of editing it");
      }
    } else if (!limit.is_null()) {
      const double lim = Stiffness(r, "stability_limit_N_per_m", where);
      out.stability_limit_N_per_m = lim;
      if (k_hi > lim) {
        Fail(where + ": 'K_N_per_m' allows up to " + Fmt(k_hi) + " N/m, above the region's own "
             "predicted stability limit " + Fmt(lim) + " N/m; rebuild the envelope with "
             "`hapticrig export-gains` instead of editing it");
      }
    }
    if (r.contains("name")) {
      if (!r.at("name").is_string()) {
        Fail(where + ": 'name' must be a string, got " + PyRepr(r.at("name")));
      }
      out.name = r.at("name").get<std::string>();
    }
    env.regions.push_back(std::move(out));
  }
  return env;
}

const EnvelopeRegion* GainsEnvelope::RegionFor(int n, double f0_Hz,
                                               double B_Ns_per_m) const noexcept {
  const EnvelopeRegion* best = nullptr;
  for (const EnvelopeRegion& r : regions) {
    if (r.n != n || !(r.f0_low_Hz <= f0_Hz && f0_Hz <= r.f0_high_Hz)) continue;
    if (!(r.B_low_Ns_per_m <= B_Ns_per_m && B_Ns_per_m <= r.B_high_Ns_per_m)) continue;
    if (best == nullptr || r.K_high_N_per_m > best->K_high_N_per_m) best = &r;
  }
  return best;
}

bool GainsEnvelope::Allows(const SpringDamperGains& g, const EnvelopeRegion** region) const noexcept {
  const EnvelopeRegion* r = RegionFor(g.n, g.f0_Hz, g.B_Ns_per_m);
  if (region != nullptr) *region = r;
  return r != nullptr && r->K_low_N_per_m <= g.K_N_per_m && g.K_N_per_m <= r->K_high_N_per_m;
}

nlohmann::json GainsEnvelope::Describe() const {
  nlohmann::json j = {{"file", path}, {"schema", schema}, {"model_hash", model_hash}};
  j["device_serial"] = device_serial ? nlohmann::json(*device_serial) : nlohmann::json();
  j["model_file"] = model_file_path
                        ? nlohmann::json{{"path", *model_file_path}, {"hash", *model_file_hash}}
                        : nlohmann::json();
  j["limit_basis"] = limit_basis.empty() ? nlohmann::json() : nlohmann::json(limit_basis);
  if (confidence) j["confidence"] = *confidence;
  j["regions"] = regions.size();
  return j;
}

nlohmann::json EnvelopeCheck::ToJson() const {
  return {{"inside", inside},
          {"violations", violations},
          {"region", region.empty() && !limit_K_N_per_m ? nlohmann::json() : nlohmann::json(region)},
          {"limit_K_N_per_m",
           limit_K_N_per_m ? nlohmann::json(*limit_K_N_per_m) : nlohmann::json()}};
}

EnvelopeCheck CheckGains(const GainsEnvelope& env, const SpringDamperGains& g) {
  EnvelopeCheck out;
  const int n = g.n;
  const double f0 = g.f0_Hz, B = g.B_Ns_per_m, K = g.K_N_per_m;
  std::vector<const EnvelopeRegion*> same_n, with_f0;
  for (const EnvelopeRegion& r : env.regions) {
    if (r.n == n) same_n.push_back(&r);
  }
  if (same_n.empty()) {
    std::vector<int> orders;
    for (const EnvelopeRegion& r : env.regions) orders.push_back(r.n);
    std::sort(orders.begin(), orders.end());
    orders.erase(std::unique(orders.begin(), orders.end()), orders.end());
    std::string list;
    for (const int o : orders) list += (list.empty() ? "" : ", ") + std::to_string(o);
    out.violations.push_back("n = " + std::to_string(n) +
                             " is outside the envelope: it allows n in [" + list + "]");
    return out;
  }
  for (const EnvelopeRegion* r : same_n) {
    if (r->f0_low_Hz <= f0 && f0 <= r->f0_high_Hz) with_f0.push_back(r);
  }
  if (with_f0.empty()) {
    std::string spans;
    for (const EnvelopeRegion* r : same_n) {
      spans += (spans.empty() ? "[" : ", [") + Fmt(r->f0_low_Hz) + ", " + Fmt(r->f0_high_Hz) + "]";
    }
    out.violations.push_back("f0 = " + Fmt(f0) + " Hz is outside the envelope for n = " +
                             std::to_string(n) + ": allowed f0 in " + spans + " Hz");
    return out;
  }
  const EnvelopeRegion* best = env.RegionFor(n, f0, B);
  if (best == nullptr) {
    std::string spans;
    for (const EnvelopeRegion* r : with_f0) {
      spans += (spans.empty() ? "[" : ", [") + Fmt(r->B_low_Ns_per_m) + ", " +
               Fmt(r->B_high_Ns_per_m) + "]";
    }
    out.violations.push_back("B = " + Fmt(B) + " Ns/m is outside the envelope for n = " +
                             std::to_string(n) + ", f0 = " + Fmt(f0) + " Hz: allowed B in " +
                             spans + " Ns/m");
    return out;
  }
  const double k_lo = best->K_low_N_per_m, k_hi = best->K_high_N_per_m;
  if (K > k_hi) {
    std::string why;
    if (best->stability_limit_N_per_m) {
      why = " (margin " + Fmt(best->margin) + " x predicted " +
            env.criterion + " limit " +
            Fmt(*best->stability_limit_N_per_m) + " N/m)";
    }
    if (env.limit_basis == "confidence" && best->confident_limit_N_per_m) {
      const double limit = best->stability_limit_N_per_m.value_or(*best->confident_limit_N_per_m);
      why = " (margin " + Fmt(best->margin) + " x the " +
            env.criterion +
            " limit that holds with probability " + Fmt(*env.confidence) + ", " +
            Fmt(std::min(*best->confident_limit_N_per_m, limit)) + " N/m; nominal " +
            Fmt(limit) + " N/m)";
    }
    out.violations.push_back("K = " + Fmt(K) + " N/m exceeds the envelope's limit " + Fmt(k_hi) +
                             " N/m for region '" + best->name + "' (n = " + std::to_string(n) +
                             ", f0 = " + Fmt(f0) + " Hz, B = " + Fmt(B) + " Ns/m)" + why);
  } else if (K < k_lo) {
    out.violations.push_back("K = " + Fmt(K) + " N/m is below the envelope's lower limit " +
                             Fmt(k_lo) + " N/m for region '" + best->name + "'");
  }
  out.inside = out.violations.empty();
  out.region = best->name;
  out.limit_K_N_per_m = k_hi;
  return out;
}

std::vector<std::string> CheckDevice(const GainsEnvelope& env, const DeviceBinding& device) {
  std::vector<std::string> out;
  if (env.device_serial && !env.device_serial->empty() && device.serial != *env.device_serial) {
    out.push_back("the envelope is for the device with serial '" + *env.device_serial +
                  "', not the connected device " + device.uri + " (serial '" + device.serial +
                  "')");
  }
  if (device.model_file.empty()) {
    if (device.model) {
      const nlohmann::json dm = device.model->ToJson();
      if (ModelHash(dm) != env.model_hash) out.push_back(ModelMismatch(env, dm));
    }
    return out;
  }
  if (env.model_file_hash) {
    std::string hash;
    try {
      hash = FileSha256(device.model_file);
    } catch (const std::invalid_argument& e) {
      out.push_back(e.what());
      return out;
    }
    if (hash != *env.model_file_hash) {
      out.push_back("the envelope was exported from model file '" + *env.model_file_path + "' (" +
                    env.model_file_hash->substr(0, 19) + "); '" + device.model_file + "' (" +
                    hash.substr(0, 19) +
                    ") is another file or was re-identified: export the gains again");
      return out;
    }
  }
  nlohmann::json dm;
  try {
    const DeviceModel m = DeviceModel::Load(device.model_file);
    dm = m.ToJson();
  } catch (const std::invalid_argument& e) {
    out.push_back(std::string("the model file named for the run is not a valid model: ") +
                  e.what());
    return out;
  }
  if (ModelHash(dm) != env.model_hash) out.push_back(ModelMismatch(env, dm));
  return out;
}

}  // namespace hapticrig
