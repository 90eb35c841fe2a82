#include "hapticrig/sysid/excitation_law.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <utility>

#include "hapticrig/common/check.h"

namespace hapticrig::sysid {

void ExcitationLawOptions::Validate() const {
  CheckPositive(period_s, "excitation law period_s", "s");
  CheckNonNegative(centring_stiffness_N_per_m, "centring_stiffness_N_per_m", "N/m");
  CheckPositive(position_range_m, "position_range_m", "m");
  CheckNonNegative(max_force_N, "excitation law max_force_N", "N");
  if (!std::isfinite(reference_position_m)) {
    ThrowInvalid("reference_position_m must be finite, got ", reference_position_m, " m");
  }
}

ExcitationLaw::ExcitationLaw(std::vector<double> signal_N, const ExcitationLawOptions& options)
    : u_(std::move(signal_N)), options_(options) {
  options_.Validate();
  for (std::size_t k = 0; k < u_.size(); ++k) {
    if (!std::isfinite(u_[k])) ThrowInvalid("excitation signal u[", k, "] is ", u_[k]);
  }
  Reset();
}

void ExcitationLaw::Reset() noexcept {
  k_ = 0;
  have_ref_ = !options_.reference_from_first_sample;
  x_ref_ = have_ref_ ? options_.reference_position_m : 0.0;
  left_range_ = false;
  left_time_s_ = left_offset_m_ = 0.0;
  peak_excursion_m_ = 0.0;
  clipped_ = 0;
}

double ExcitationLaw::Update(double x_hat_m) noexcept {
  const std::size_t k = k_++;
  if (left_range_) return 0.0;  // stopping: the loop ends at the next tick
  if (!have_ref_) {
    x_ref_ = x_hat_m;
    have_ref_ = true;
  }
  const double d = x_hat_m - x_ref_;
  peak_excursion_m_ = std::max(peak_excursion_m_, std::abs(d));
  const double R = options_.position_range_m;
  if (!(std::abs(d) <= R)) {  // also catches a NaN position
    left_range_ = true;
    left_time_s_ = static_cast<double>(k) * options_.period_s;
    left_offset_m_ = d;
    if (loop_ != nullptr) loop_->RequestStop();
    return 0.0;
  }
  const double kc = options_.centring_stiffness_N_per_m;
  const double wall = std::max(std::abs(d) - 0.7 * R, 0.0);
  const double centre = -kc * d - 20.0 * kc * wall * (d > 0.0 ? 1.0 : -1.0);
  const double raw = (k < u_.size() ? u_[k] : 0.0) + centre;
  const double limit = options_.max_force_N;
  const double f = limit > 0.0 ? std::clamp(raw, -limit, limit) : raw;
  if (f != raw) ++clipped_;
  if (noise_ != nullptr) noise_->ArmNextWrite();
  return f;
}

ActuatorNoiseDevice::ActuatorNoiseDevice(Device& inner, double force_noise_N, std::uint64_t seed)
    : inner_(inner), sigma_N_(force_noise_N), rng_(seed ^ 0x9e3779b97f4a7c15ull) {
  CheckNonNegative(force_noise_N, "force_noise_N", "N");
}

void ActuatorNoiseDevice::DoConfigure() {
  if (inner_.state() == LifecycleState::kUnconfigured) inner_.Configure();
}

void ActuatorNoiseDevice::DoActivate() {
  if (inner_.state() == LifecycleState::kInactive) inner_.Activate();
}

void ActuatorNoiseDevice::DoDeactivate() {
  if (inner_.state() == LifecycleState::kActive) inner_.Deactivate();
}

IoStatus ActuatorNoiseDevice::DoWrite(double force_N) noexcept {
  if (armed_) {
    armed_ = false;
    if (sigma_N_ > 0.0) force_N += sigma_N_ * normal_(rng_);
  }
  return inner_.Write(force_N);
}

ExcitationLoopRun RunExcitationLoop(Device& device, ExcitationLaw& law,
                                    const LoopOptions& loop_options, const std::string& log_path,
                                    const nlohmann::json& header,
                                    const nlohmann::json& summary_extra) {
  loop_options.Validate();
  const std::uint64_t n =
      static_cast<std::uint64_t>(std::llround(loop_options.duration_s * loop_options.rate_hz));
  // Lockstep: exactly n ticks. Paced: read timeouts and rejected reports are
  // ticks too, so leave room for as many again.
  const bool lockstep = loop_options.clock == ClockSource::kLockstep;
  const std::size_t capacity = static_cast<std::size_t>(lockstep ? n + 1 : 2 * n + 1024);

  ExcitationLoopRun out;
  out.records.reserve(capacity);
  out.log_path = log_path;
  LoopOptions lo = loop_options;
  lo.time_origin_ns = MonotonicNs();
  std::unique_ptr<LogWriter> log;
  if (!log_path.empty()) {
    nlohmann::json h = header;
    h["time_origin"] = {{"clock", "CLOCK_MONOTONIC"}, {"monotonic_ns", lo.time_origin_ns}};
    LogWriterOptions wo;
    // A lockstep run pushes faster than the writer drains: hold all of it.
    if (lockstep) {
      wo.ring_capacity_records = std::max<std::size_t>(wo.ring_capacity_records, capacity);
    }
    log = std::make_unique<LogWriter>(log_path, h, wo);
  }
  law.Reset();
  RealtimeLoop loop(device, law, lo, log.get());
  loop.set_record_buffer(&out.records);
  law.set_stop_target(&loop);
  try {
    out.loop = loop.Run();
  } catch (...) {
    law.set_stop_target(nullptr);
    if (log) log->Close({{"error", "the loop did not start"}});
    throw;
  }
  law.set_stop_target(nullptr);
  if (log) {
    nlohmann::json s = out.loop.ToJson();
    s["excitation_law"] = {{"samples", law.samples()},
                           {"reference_position_m", law.reference_position_m()},
                           {"peak_excursion_m", law.peak_excursion_m()},
                           {"clipped_samples", law.clipped_samples()},
                           {"left_range", law.left_range()},
                           {"left_range_time_s", law.left_range_time_s()},
                           {"left_range_offset_m", law.left_range_offset_m()}};
    if (summary_extra.is_object()) s.update(summary_extra);
    out.log = log->Close(s);
  }
  return out;
}

std::vector<LogRecord> ReadLogRecords(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("log: cannot open '" + path + "'");
  std::string first;
  std::getline(in, first);
  const std::string magic = "HAPTICRIG-LOG 1";
  if (first.rfind(magic, 0) != 0) {
    throw std::runtime_error("log: '" + path + "' is not a hapticrig log (no '" + magic +
                             "' line)");
  }
  const auto hb = first.find("header_bytes="), rb = first.find("record_bytes=");
  if (hb == std::string::npos || rb == std::string::npos) {
    throw std::runtime_error("log: '" + path + "': bad first line '" + first + "'");
  }
  const std::size_t header_bytes = std::stoul(first.substr(hb + 13));
  const std::size_t record_bytes = std::stoul(first.substr(rb + 13));
  if (record_bytes != sizeof(LogRecord)) {
    throw std::runtime_error("log: '" + path + "' has records of " +
                             std::to_string(record_bytes) + " bytes, this reader knows " +
                             std::to_string(sizeof(LogRecord)));
  }
  in.seekg(0, std::ios::end);
  const std::size_t size = static_cast<std::size_t>(in.tellg());
  if (size < header_bytes) throw std::runtime_error("log: '" + path + "': header is cut short");
  const std::size_t count = (size - header_bytes) / record_bytes;  // a torn tail is ignored
  std::vector<LogRecord> records(count);
  in.seekg(static_cast<std::streamoff>(header_bytes));
  in.read(reinterpret_cast<char*>(records.data()),
          static_cast<std::streamsize>(count * record_bytes));
  if (!in) throw std::runtime_error("log: '" + path + "': cannot read the records");
  for (std::size_t i = 0; i < count; ++i) {
    if (!RecordIntact(records[i])) {
      throw std::runtime_error("log: '" + path + "': record " + std::to_string(i) +
                               " fails its checksum (corrupted file)");
    }
  }
  return records;
}

IdentificationRecord LogRecordsToIdentificationRecord(const std::vector<LogRecord>& records,
                                                      double period_s, double delta_m,
                                                      double max_force_N,
                                                      const std::string& description) {
  CheckPositive(period_s, "log period_s", "s");
  IdentificationRecord rec;
  rec.delta_m = delta_m;
  rec.period_s = period_s;
  rec.max_force_N = max_force_N;
  rec.description = description;
  rec.time_s.reserve(records.size());
  rec.position_m.reserve(records.size());
  rec.force_N.reserve(records.size());
  bool first = true;
  std::uint64_t tick0 = 0;
  for (const LogRecord& r : records) {
    if ((r.flags & (kFlagReadTimeout | kFlagReadError)) != 0) continue;
    if (first) {
      tick0 = r.tick;
      first = false;
    }
    rec.time_s.push_back(static_cast<double>(r.tick - tick0) * period_s);
    rec.position_m.push_back(r.x_hat_m);
    rec.force_N.push_back(r.force_command_N);
  }
  return rec;
}

IdentificationRecord IdentificationRecordFromLog(const std::string& path) {
  const nlohmann::json h = ReadLogHeader(path);
  const auto number = [&](const char* group, const char* key) {
    if (!h.contains(group) || !h[group].is_object() || !h[group].contains(key) ||
        !h[group][key].is_number()) {
      throw std::runtime_error("log: '" + path + "' has no number " + group + "." + key +
                               " in its header; is it an excitation trial log?");
    }
    return h[group][key].get<double>();
  };
  const double period_s = number("device", "period_s");
  const double counts_per_m = number("device", "counts_per_m");
  const double max_force_N = number("excitation", "max_force_N");
  const bool described = h.contains("description") && h["description"].is_string();
  const std::string description = described ? h["description"].get<std::string>() : path;
  return LogRecordsToIdentificationRecord(ReadLogRecords(path), period_s,
                                          counts_per_m > 0.0 ? 1.0 / counts_per_m : 0.0,
                                          max_force_N, description);
}

}  // namespace hapticrig::sysid
