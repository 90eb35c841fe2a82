#pragma once
/// @file
/// The safe-gains envelope (`gains.json`) in C++: reader, validator and the
/// gains / device checks, with the rules and messages of the Python reader
/// (python/hapticrig/envelope.py, which documents the schema):
///
///  - schema "hapticrig.gains_envelope/2" or the older "/1";
///  - device_model a valid DeviceModel; model_hash = "sha256:" + SHA-256 of
///    the canonical JSON of {m_kg, b_Ns_per_m, c_N, delta_m, T_s, td_s,
///    max_force_N} exactly as Python's json.dumps(sort_keys=True,
///    separators=(",", ":")) writes it (floats as Python's repr);
///  - device_serial a string when present; model_file {"path", "hash"};
///  - regions: n an integer >= 0, finite [low, high] intervals of f0 > 0 Hz,
///    B >= 0 Ns/m, K >= 0 N/m, margin in (0, 1]; /1: K high <= the region's
///    stability_limit_N_per_m when given; /2: limit_basis, certification and
///    K high <= min(basis limit, margin x basis limit x (1 + 1e-9)).
///  - a file must be strict JSON (RFC 8259: no NaN/Infinity literals, no
///    number beyond the range of a double) in UTF-8 without a byte-order mark.
///
/// Gains (K, B, f0, n) are inside when a region has the same n, contains f0
/// and B, and K_low <= K <= K_high; the most permissive such region decides.
/// Allows() is the same test without allocation for the real-time tick.
#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "hapticrig/control/control_law.h"
#include "hapticrig/model/device_model.h"

namespace hapticrig {

/// The envelope file is malformed (the message names the file and the field).
class EnvelopeError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// "sha256:<64 hex>" of `bytes` (OpenSSL's libcrypto).
std::string Sha256Hex(const std::string& bytes);
/// "sha256:<hex>" of a file's bytes; throws std::invalid_argument naming the
/// file when it cannot be read.
std::string FileSha256(const std::string& path);
/// `x` as Python's repr(float) writes it (shortest round-trip digits,
/// "1e-05", "0.001", "1e+16", "3.0", "inf", "nan").
std::string PythonFloatRepr(double x);
/// The envelope's model_hash of a model dict (the 7 physical fields, a
/// missing one as 0.0, booleans as 0/1 as Python's float() does). Throws
/// std::invalid_argument naming the field when one is not a number.
std::string ModelHash(const nlohmann::json& model);
std::string ModelHash(const DeviceModel& model);

struct EnvelopeRegion {
  std::string name;
  int n = 0;                      ///< filter order (exact match)
  double f0_low_Hz = 0.0, f0_high_Hz = 0.0;
  double B_low_Ns_per_m = 0.0, B_high_Ns_per_m = 0.0;
  double K_low_N_per_m = 0.0, K_high_N_per_m = 0.0;
  double margin = 1.0;            ///< fraction of the basis limit allowed
  std::optional<double> stability_limit_N_per_m;  ///< nominal limit over the cell [N/m]
  std::optional<double> confident_limit_N_per_m;  ///< /2 confidence basis [N/m]
  std::string certification;      ///< /2: "monotone" or "refined"; "" for /1
};

struct GainsEnvelope {
  static constexpr const char* kSchema = "hapticrig.gains_envelope/2";
  static constexpr const char* kSchemaV1 = "hapticrig.gains_envelope/1";

  std::string path;               ///< the file read ("" when parsed from memory)
  std::string schema;
  DeviceModel device_model;
  std::string model_name;         ///< device_model.name ("" if none)
  std::string model_hash;         ///< "sha256:..."
  std::optional<std::string> device_serial;  ///< only this device ("" binds none)
  std::optional<std::string> model_file_path, model_file_hash;
  std::string criterion;          ///< e.g. "uncoupled stability (Eq. 22)"; "stability" if absent
  std::string limit_basis;        ///< /2: "margin" or "confidence"; "" for /1
  std::optional<double> confidence;  ///< /2 confidence basis: P
  std::vector<EnvelopeRegion> regions;
  nlohmann::json device_model_json;  ///< the file's device_model as written

  /// Reads and validates; throws EnvelopeError naming the file and field.
  static GainsEnvelope Load(const std::string& path);
  /// Validates bytes as read from `source` (the name used in messages).
  static GainsEnvelope Parse(const std::string& text, const std::string& source);
  static GainsEnvelope FromJson(const nlohmann::json& data, const std::string& source);

  /// The most permissive region of (n, f0, B) or nullptr; noexcept, no allocation.
  const EnvelopeRegion* RegionFor(int n, double f0_Hz, double B_Ns_per_m) const noexcept;
  /// True when the gains are inside (see the file comment); noexcept, no
  /// allocation. `region` (optional) receives the deciding region (or null).
  bool Allows(const SpringDamperGains& g, const EnvelopeRegion** region = nullptr) const noexcept;
  /// The header record: file, schema, model_hash, device_serial, model_file, basis.
  nlohmann::json Describe() const;
};

struct EnvelopeCheck {
  bool inside = false;
  std::vector<std::string> violations;  ///< one sentence per exceeded limit
  std::string region;                   ///< the region the gains fall in ("" if none)
  std::optional<double> limit_K_N_per_m;  ///< that region's K high [N/m]
  nlohmann::json ToJson() const;          ///< {inside, violations, region, limit_K_N_per_m}
};

/// The gains against the envelope, one sentence per violation naming the
/// limit (the messages of envelope.check_gains).
EnvelopeCheck CheckGains(const GainsEnvelope& envelope, const SpringDamperGains& gains);

/// What a run binds the envelope to: the connected device and, when the user
/// names one, the model file the gains are for.
struct DeviceBinding {
  std::string uri;
  std::string serial;           ///< the serial the device reports
  std::string model_file;       ///< "" when the user named none
  std::optional<DeviceModel> model;  ///< a model named otherwise (shipped name), when no file
};

/// Violations of the envelope's binding (empty: bound): the device serial,
/// the model file's bytes (when the envelope records them) and its model
/// hash (the messages of envelope.check_device).
std::vector<std::string> CheckDevice(const GainsEnvelope& envelope, const DeviceBinding& device);

/// "%.6g" as Python's f"{x:.6g}".
std::string FormatG6(double x);

}  // namespace hapticrig
