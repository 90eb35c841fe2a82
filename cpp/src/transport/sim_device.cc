#include "hapticrig/transport/sim_device.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <limits>
#include <mutex>
#include <sstream>

#include "hapticrig/common/check.h"

namespace hapticrig {

PlantParameters SimDevice::MakeParameters(const DeviceModel& model,
                                          const SimDeviceOptions& options) {
  PlantParameters p = PlantParameters::FromModel(model);
  p.kappa = options.kappa;
  p.human = options.human;
  p.x0_m = options.x0_m;
  p.v0_m_s = options.v0_m_s;
  p.seed = options.seed;
  return p;
}

SimDevice::SimDevice(const DeviceModel& model, const SimDeviceOptions& options)
    : model_(model), options_(options), plant_(MakeParameters(model, options), options.plant) {
  if (!(std::isfinite(options.force_resolution_N) && options.force_resolution_N >= 0.0)) {
    ThrowInvalid("sim device: force_resolution must be finite and >= 0 N (0: the force as "
                 "given, e.g. 0.001 for a rig's 1 mN command unit), got ",
                 options.force_resolution_N);
  }
  // FNV-1a (64 bit) of the simulated plant's parameters (not names, uncertainties, provenance).
  const nlohmann::json plant = {{"m_kg", model_.m_kg},       {"b_Ns_per_m", model_.b_Ns_per_m},
                                {"c_N", model_.c_N},         {"delta_m", model_.delta_m},
                                {"T_s", model_.T_s},         {"td_s", model_.td_s},
                                {"max_force_N", model_.max_force_N}};
  std::uint64_t h = 1469598103934665603ULL;
  for (const unsigned char c : plant.dump()) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  char buf[24];
  std::snprintf(buf, sizeof(buf), "SIM-%016llx", static_cast<unsigned long long>(h));
  serial_ = buf;
}

DeviceInfo SimDevice::Info() const {
  DeviceInfo info;
  info.uri = options_.uri.empty() ? "sim://" + (model_.name.empty() ? "model" : model_.name)
                                  : options_.uri;
  info.kind = "sim";
  info.name = "simulated " + (model_.description.empty() ? model_.name : model_.description);
  info.serial = serial_;
  info.firmware_version = "hapticrig-sim 1";
  info.delta_m = model_.delta_m;
  info.counts_per_m = model_.delta_m > 0.0 ? 1.0 / model_.delta_m : 0.0;
  info.max_force_N = model_.max_force_N;
  info.force_resolution_N = options_.force_resolution_N;
  info.period_s = model_.T_s;
  return info;
}

void SimDevice::ResetState(double x_m, double v_m_s) {
  if (state() == LifecycleState::kFinalized) {
    throw std::runtime_error("sim device: cannot reset a finalized device");
  }
  plant_.ResetTo(x_m, v_m_s);
  fresh_ = true;
}

void SimDevice::ResetState() { ResetState(options_.x0_m, options_.v0_m_s); }

void SimDevice::SetHuman(const HumanCoupling& human) {
  if (state() == LifecycleState::kFinalized) {
    throw std::runtime_error("sim device: cannot change a finalized device");
  }
  SimDeviceOptions o = options_;
  o.human = human;
  plant_ = Plant(MakeParameters(model_, o), o.plant);
  options_ = o;
  fresh_ = true;
}

void SimDevice::DoConfigure() {
  plant_.Reset();
  fresh_ = true;
  reads_ = 0;
  writes_ = 0;
}

IoStatus SimDevice::DoRead(DeviceSample* out) noexcept {
  if (fresh_) {
    fresh_ = false;
  } else {
    plant_.Advance();
  }
  if (model_.delta_m > 0.0) {
    out->encoder_counts = plant_.encoder_counts();
    out->position_m = static_cast<double>(out->encoder_counts) * model_.delta_m;
  } else {
    out->encoder_counts = 0;
    out->position_m = plant_.position_m();
  }
  out->device_time_us = std::llround(plant_.time_s() * 1e6);
  out->sequence = ++reads_;
  out->echoed_sequence = writes_;
  out->measured_force_N = std::numeric_limits<double>::quiet_NaN();
  out->status_flags = 0;
  return IoStatus::kOk;
}

IoStatus SimDevice::DoWrite(double force_N) noexcept {
  const double r = options_.force_resolution_N;
  plant_.SetCommand(r > 0.0 ? std::round(force_N / r) * r : force_N);
  ++writes_;
  return IoStatus::kOk;
}

const std::vector<std::string>& SimUriKeys() {
  static const std::vector<std::string> keys = {
      "m", "b", "c", "delta", "T", "td", "max_force", "kappa", "m_h", "b_h", "k_h",
      "x_hand", "F_ext", "x0", "v0", "event_substeps", "event_tolerance",
      // Plant elements (issue 14).
      "mode_f_hz", "mode_zeta", "mode_mass_ratio", "amp_bw_hz", "c_static", "enc_jitter_counts",
      "seed", "force_resolution"};
  return keys;
}

namespace {

std::string KeyList() {
  std::ostringstream os;
  const auto& keys = SimUriKeys();
  for (std::size_t i = 0; i < keys.size(); ++i) os << (i ? ", " : "") << keys[i];
  return os.str();
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// The file's bytes, or false when it cannot be read (DeviceModel::Load then
// says why).
bool ReadFileBytes(const std::string& path, std::string* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return false;
  out->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return !in.bad();
}

// DeviceModel::Load, reusing the model parsed from the same path while the
// file's bytes are unchanged: an experiment opens the same simulated device
// for every trial, and parsing the model file was about a tenth of a short
// lockstep trial's cost. The bytes are compared, not a timestamp (file times
// are jiffy-coarse), and an entry is kept only if the file did not change
// while it was parsed.
DeviceModel LoadModelFile(const std::string& path) {
  static std::mutex mu;
  static std::string cached_path, cached_bytes;
  static DeviceModel cached_model;
  static bool have = false;
  std::string bytes;
  const bool readable = ReadFileBytes(path, &bytes);
  if (readable) {
    std::lock_guard<std::mutex> lock(mu);
    if (have && cached_path == path && cached_bytes == bytes) return cached_model;
  }
  DeviceModel model = DeviceModel::Load(path);
  std::string after;
  if (readable && ReadFileBytes(path, &after) && after == bytes) {
    std::lock_guard<std::mutex> lock(mu);
    cached_path = path;
    cached_bytes = std::move(bytes);
    cached_model = model;
    have = true;
  }
  return model;
}

}  // namespace

std::unique_ptr<SimDevice> OpenSimDevice(const DeviceUri& uri, const std::string& calibration_dir) {
  if (uri.scheme != "sim") {
    ThrowInvalid("'", uri.text, "' is not a sim:// URI");
  }
  if (uri.target.empty()) {
    ThrowInvalid("device URI '", uri.text, "' names no model; use sim://phantom, sim://example "
                 "or sim://FILE.json");
  }
  std::string path;
  if (EndsWith(uri.target, ".json")) {
    path = uri.target;
  } else {
    if (uri.target.find('/') != std::string::npos) {
      ThrowInvalid("device URI '", uri.text, "': '", uri.target,
                   "' is neither a shipped model name nor a .json file");
    }
    if (calibration_dir.empty()) {
      ThrowInvalid("device URI '", uri.text, "' names the shipped model '", uri.target,
                   "' but no calibration directory was given");
    }
    path = calibration_dir + "/" + uri.target + "/model.json";
    if (!std::ifstream(path)) {
      ThrowInvalid("device URI '", uri.text, "': no shipped model '", uri.target, "' (looked for ",
                   path, ")");
    }
  }
  DeviceModel model = LoadModelFile(path);
  SimDeviceOptions options;
  options.uri = uri.text;
  for (const auto& [key, value] : uri.query) {
    const double v = ParseUriNumber(key, value, uri.text);
    if (key == "m") model.m_kg = v;
    else if (key == "b") model.b_Ns_per_m = v;
    else if (key == "c") model.c_N = v;
    else if (key == "delta") model.delta_m = v;
    else if (key == "T") model.T_s = v;
    else if (key == "td") model.td_s = v;
    else if (key == "max_force") model.max_force_N = v;
    else if (key == "kappa") options.kappa = v;
    else if (key == "m_h") options.human.m_h_kg = v;
    else if (key == "b_h") options.human.b_h_Ns_per_m = v;
    else if (key == "k_h") options.human.k_h_N_per_m = v;
    else if (key == "x_hand") options.human.hand_position_m = v;
    else if (key == "F_ext") options.human.force_N = v;
    else if (key == "force_resolution") options.force_resolution_N = v;
    else if (key == "x0") options.x0_m = v;
    else if (key == "v0") options.v0_m_s = v;
    else if (key == "event_substeps") {
      if (v != std::floor(v) || v < 1 || v > 1e6) {
        ThrowInvalid("device URI '", uri.text, "': event_substeps must be an integer in [1, 1e6], got '",
                     value, "'");
      }
      options.plant.event_substeps = static_cast<int>(v);
    } else if (key == "event_tolerance") options.plant.event_tolerance_s = v;
    // Plant elements (issue 14): override the model file's.
    else if (key == "mode_f_hz") model.elements.mode_f_hz = v;
    else if (key == "mode_zeta") model.elements.mode_zeta = v;
    else if (key == "mode_mass_ratio") model.elements.mode_mass_ratio = v;
    else if (key == "amp_bw_hz") model.elements.amp_bw_hz = v;
    else if (key == "c_static") model.elements.c_static_N = v;
    else if (key == "enc_jitter_counts") model.elements.enc_jitter_counts = v;
    else if (key == "seed") {
      if (v != std::floor(v) || v < 0 || v > 9007199254740992.0) {
        ThrowInvalid("device URI '", uri.text, "': seed must be an integer in [0, 2^53], got '",
                     value, "'");
      }
      options.seed = static_cast<std::uint64_t>(v);
    } else {
      ThrowInvalid("device URI '", uri.text, "': unknown key '", key, "' (value '", value,
                   "'); accepted keys: ", KeyList());
    }
  }
  try {
    model.Validate();
    return std::make_unique<SimDevice>(model, options);
  } catch (const std::invalid_argument& e) {
    ThrowInvalid("device URI '", uri.text, "': ", e.what());
  }
}

}  // namespace hapticrig
