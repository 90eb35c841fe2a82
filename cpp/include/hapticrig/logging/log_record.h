#pragma once
/// @file
/// One logged loop tick: a fixed-size, little-endian, 96-byte binary record.
///
/// A log file (schema "hapticrig.log/1") is
///   line 1 (ASCII):  "HAPTICRIG-LOG 1 header_bytes=H record_bytes=96\n"
///   then a JSON header padded with spaces to H bytes in total (schema of the
///   records, units, device description, gains, loop settings, and, once the
///   run has ended cleanly, a "summary" with the loop statistics),
///   then records of exactly 96 bytes each, one per tick, in tick order.
/// A file whose length is not H + k * 96 ends in a torn record (the writer was
/// killed inside a write); readers ignore that partial record. Every record
/// carries a checksum so corruption is detected per record:
///   checksum = (0x9E3779B9 + Σ_{i=0}^{22} (2i + 1) w_i) mod 2^32,
/// with w_i the i-th little-endian uint32 word of the record (bytes 4i..4i+3).
/// Python: hapticrig.logfile.load(path) -> numpy structured array in one call.
#include <cstddef>
#include <cstdint>

#include <nlohmann/json.hpp>

namespace hapticrig {

/// Loop flags of one record (bit mask in LogRecord::flags).
enum LogFlag : std::uint32_t {
  kFlagReadTimeout = 1u << 0,    ///< no fresh sample this tick (law not advanced)
  kFlagReadError = 1u << 1,      ///< read failed (disconnect, protocol error, fault)
  kFlagWriteError = 1u << 2,     ///< the force command was not accepted
  kFlagSaturated = 1u << 3,      ///< force clipped at the device maximum
  kFlagVelocityBrake = 1u << 4,  ///< velocity limit exceeded: braking force commanded
  kFlagInstability = 1u << 5,    ///< instability detector tripped (force zero)
  kFlagLate = 1u << 6,           ///< one or more deadlines were missed before this tick
  kFlagSequenceGap = 1u << 7,    ///< the device sequence skipped reports before this tick
  kFlagStopping = 1u << 8,       ///< the loop is stopping; force zero commanded
  kFlagGainChanged = 1u << 9,    ///< new gains took effect this tick (GainGuard)
  kFlagGainRefused = 1u << 10,   ///< a gain change was refused this tick; the last allowed stay
};

struct LogRecord {
  std::int64_t host_time_ns = 0;     ///< CLOCK_MONOTONIC at the tick, since run start [ns]
  std::int64_t device_time_us = 0;   ///< device clock [µs]
  std::uint64_t tick = 0;            ///< deadline index since run start (gaps = overruns)
  std::int64_t encoder_counts = 0;   ///< raw encoder count
  double x_hat_m = 0.0;              ///< quantized position x̂ [m]
  double velocity_m_s = 0.0;         ///< the law's velocity estimate [m/s] (NaN: none)
  double force_law_N = 0.0;          ///< force asked by the control law [N]
  double force_command_N = 0.0;      ///< force written after the safety interlocks [N]
  double measured_force_N = 0.0;     ///< measured force [N] (NaN: not measured)
  std::uint32_t sequence = 0;        ///< device report sequence
  std::uint32_t echoed_sequence = 0; ///< newest host command sequence the device saw
  std::uint32_t device_status = 0;   ///< device status bits
  std::uint32_t flags = 0;           ///< LogFlag bits
  std::uint32_t compute_ns = 0;      ///< tick compute time (read return -> write return) [ns]
  std::uint32_t checksum = 0;        ///< see file comment; set by SealRecord
};
static_assert(sizeof(LogRecord) == 96, "LogRecord must be exactly 96 bytes");
static_assert(offsetof(LogRecord, checksum) == 92, "checksum must be the last word");

/// The checksum of the first 92 bytes (see the file comment).
std::uint32_t RecordChecksum(const LogRecord& r) noexcept;
/// Sets r->checksum. noexcept, no allocation (called in the tick).
inline void SealRecord(LogRecord* r) noexcept { r->checksum = RecordChecksum(*r); }
inline bool RecordIntact(const LogRecord& r) noexcept { return RecordChecksum(r) == r.checksum; }

/// The record schema for the file header: [{name, type (numpy), offset, unit, description}].
nlohmann::json LogRecordSchema();
/// {"read_timeout": 1, ...}: the LogFlag bits by name.
nlohmann::json LogFlagNames();

}  // namespace hapticrig
