#include "hapticrig/logging/log_record.h"

#include <cstring>

namespace hapticrig {

namespace {
// Words i and i + 1 (little-endian halves) of a 64-bit field at word i.
std::uint32_t PairTerm(std::uint64_t v, std::uint32_t i) noexcept {
  return (2u * i + 1u) * static_cast<std::uint32_t>(v) +
         (2u * i + 3u) * static_cast<std::uint32_t>(v >> 32);
}
std::uint64_t Bits(double d) noexcept {
  std::uint64_t u;
  std::memcpy(&u, &d, sizeof(u));
  return u;
}
}  // namespace

// The sum over the 23 words, field by field: each field is read at its own
// width (no 16-byte reloads of a record just written with 8-byte stores, which
// stall store forwarding in the tick), the same value as the word loop.
std::uint32_t RecordChecksum(const LogRecord& r) noexcept {
  static_assert(offsetof(LogRecord, measured_force_N) == 64 && offsetof(LogRecord, sequence) == 72,
                "the checksum's word indices follow the record layout");
  std::uint32_t sum = 0x9E3779B9u;
  sum += PairTerm(static_cast<std::uint64_t>(r.host_time_ns), 0);
  sum += PairTerm(static_cast<std::uint64_t>(r.device_time_us), 2);
  sum += PairTerm(r.tick, 4);
  sum += PairTerm(static_cast<std::uint64_t>(r.encoder_counts), 6);
  sum += PairTerm(Bits(r.x_hat_m), 8);
  sum += PairTerm(Bits(r.velocity_m_s), 10);
  sum += PairTerm(Bits(r.force_law_N), 12);
  sum += PairTerm(Bits(r.force_command_N), 14);
  sum += PairTerm(Bits(r.measured_force_N), 16);
  sum += 37u * r.sequence + 39u * r.echoed_sequence + 41u * r.device_status + 43u * r.flags +
         45u * r.compute_ns;
  return sum;
}

nlohmann::json LogRecordSchema() {
  struct Field {
    const char* name;
    const char* type;
    std::size_t offset;
    const char* unit;
    const char* description;
  };
  const Field fields[] = {
      {"host_time_ns", "<i8", offsetof(LogRecord, host_time_ns), "ns",
       "CLOCK_MONOTONIC at the tick minus run start"},
      {"device_time_us", "<i8", offsetof(LogRecord, device_time_us), "us", "device clock"},
      {"tick", "<u8", offsetof(LogRecord, tick), "1",
       "deadline index since run start; gaps are missed deadlines"},
      {"encoder_counts", "<i8", offsetof(LogRecord, encoder_counts), "count", "raw encoder"},
      {"x_hat_m", "<f8", offsetof(LogRecord, x_hat_m), "m", "quantized position"},
      {"velocity_m_s", "<f8", offsetof(LogRecord, velocity_m_s), "m/s",
       "velocity estimate of the control law (NaN: none)"},
      {"force_law_N", "<f8", offsetof(LogRecord, force_law_N), "N",
       "force asked by the control law"},
      {"force_command_N", "<f8", offsetof(LogRecord, force_command_N), "N",
       "force written to the device after the safety interlocks"},
      {"measured_force_N", "<f8", offsetof(LogRecord, measured_force_N), "N",
       "measured force (NaN: not measured)"},
      {"sequence", "<u4", offsetof(LogRecord, sequence), "1", "device report sequence"},
      {"echoed_sequence", "<u4", offsetof(LogRecord, echoed_sequence), "1",
       "newest host command sequence seen by the device"},
      {"device_status", "<u4", offsetof(LogRecord, device_status), "bits",
       "device status flags"},
      {"flags", "<u4", offsetof(LogRecord, flags), "bits", "loop flags (see 'flags')"},
      {"compute_ns", "<u4", offsetof(LogRecord, compute_ns), "ns",
       "tick compute time, read return to write return"},
      {"checksum", "<u4", offsetof(LogRecord, checksum), "1",
       "(0x9E3779B9 + sum_i (2i+1) w_i) mod 2^32 over the first 23 uint32 words"},
  };
  nlohmann::json out = nlohmann::json::array();
  for (const Field& f : fields) {
    out.push_back({{"name", f.name},
                   {"type", f.type},
                   {"offset", f.offset},
                   {"unit", f.unit},
                   {"description", f.description}});
  }
  return out;
}

nlohmann::json LogFlagNames() {
  return {{"read_timeout", kFlagReadTimeout},   {"read_error", kFlagReadError},
          {"write_error", kFlagWriteError},     {"saturated", kFlagSaturated},
          {"velocity_brake", kFlagVelocityBrake}, {"instability", kFlagInstability},
          {"late", kFlagLate},                  {"sequence_gap", kFlagSequenceGap},
          {"stopping", kFlagStopping},          {"gain_changed", kFlagGainChanged},
          {"gain_refused", kFlagGainRefused}};
}

}  // namespace hapticrig
