#pragma once
/// @file
/// The host side of the rig protocol (rig/protocol.md), independent of how the
/// 64-byte reports move (hidapi, libusb). The ReportTransports move bytes;
/// RigLink turns them into samples and commands and accounts for every report;
/// RigDevice (rig_device.h) runs it for either transport.
///
/// Conversions (description report of the device):
///   position_m  = encoder_counts · hr_metres_per_count        (x̂ = Δ·counts, quantized)
///   force units = ForceToUnits(force_N), force_N = UnitsToForce(units)
///   measured_force_N = UnitsToForce(measured_force_units)      (NaN if not measured)
///
/// Accounting identity, checked by the tests:
///   reports_received = accepted + rejected_total
///   device reports sent = reports_received + lost (+ reports still in flight)
///   accepted = samples_used + stale_drained
/// Round-trip latency: time from sending command sequence k to the host reading
/// the first STATE report whose echoed_host_sequence is >= k. In a paced loop
/// (write, sleep to the next deadline, read) this includes the wait for the
/// next tick; a ping-pong (Write, then Read at once) measures the transport's
/// own round trip.
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "hapticrig/device/device.h"
#include "hapticrig_protocol.h"

namespace hapticrig {

/// Every report the link saw, by fate.
struct RigLinkCounters {
  std::uint64_t commands_sent = 0;     ///< COMMAND reports handed to the transport
  std::uint64_t commands_failed = 0;   ///< COMMAND reports the transport could not send
  std::uint64_t reports_received = 0;  ///< STATE buffers received
  std::uint64_t accepted = 0;          ///< decoded and in sequence
  std::uint64_t rejected_total = 0;    ///< rejected for any reason
  std::array<std::uint64_t, HR_REASON_COUNT> rejected{};  ///< by hr_reason (index 0 unused)
  std::uint64_t lost = 0;              ///< device sequence numbers never received
  std::uint64_t stale_drained = 0;     ///< accepted, but superseded by a newer one in the same Read
  std::uint64_t samples_used = 0;      ///< samples returned by Read
  std::uint64_t read_timeouts = 0;     ///< Reads that found no fresh report in time
  std::uint64_t fault_reports = 0;     ///< samples with e-stop or (while enabled) watchdog tripped
};

/// Round-trip statistics in microseconds; percentiles from a 10 µs histogram.
struct LatencyStats {
  std::uint64_t count = 0;
  double min_us = 0.0, mean_us = 0.0, p50_us = 0.0, p99_us = 0.0, max_us = 0.0;
};

/// One line, e.g. "sent 2000 commands, received 2001 reports (2001 accepted,
/// 0 rejected), 0 lost, 0 stale".
std::string FormatCounters(const RigLinkCounters& c);
class RigLink;
/// `last_error` (may be empty) then, when there is a link, its counters: the
/// Device::Diagnostics() line of the rig transports.
std::string FormatDiagnostics(const char* last_error, const RigLink* link);
/// "round trip over 1999 commands: min 41 us, p50 60 us, p99 120 us, max 300 us".
std::string FormatLatency(const LatencyStats& s);

/// Force [N] -> command units: round(force_N / hr_newtons_per_unit) clamped to
/// ±max_force_units; a non-finite force is 0.
std::int16_t ForceToUnits(double force_N, const hr_description_report& d) noexcept;
/// Command units -> force [N]: units · hr_newtons_per_unit.
double UnitsToForce(std::int32_t units, const hr_description_report& d) noexcept;

/// Converts the device description to DeviceInfo fields (uri/kind/name are the caller's).
void FillInfoFromDescription(const hr_description_report& d, DeviceInfo* info);

class RigLink {
 public:
  /// `watchdog_timeout_ms` goes into every command; the description must be
  /// one that hr_decode_description accepted.
  RigLink(const hr_description_report& description, std::uint16_t watchdog_timeout_ms);

  /// Offers one received STATE buffer at host time now_ns. On HR_OK, *out is
  /// the new sample (a previous unreturned sample becomes stale; see
  /// MarkUsed). Counts the outcome. noexcept, no allocation.
  hr_reason OnReport(const std::uint8_t* buf, std::size_t len, std::int64_t now_ns,
                     DeviceSample* out) noexcept;

  /// Call once per Read that returns a sample: the newest accepted report is
  /// used, the other accepted ones since the last call count as stale.
  void MarkUsed() noexcept;
  /// Number of reports accepted since the last MarkUsed.
  std::uint32_t pending() const noexcept { return pending_; }

  /// Encodes the next COMMAND (host sequence +1) for force_N at host time now_ns.
  void MakeCommand(double force_N, bool enable, std::int64_t now_ns,
                   std::uint8_t out[HR_REPORT_SIZE]) noexcept;
  /// The transport reports whether the last MakeCommand buffer was sent.
  void OnCommandSent(bool ok) noexcept;
  void CountTimeout() noexcept { ++counters_.read_timeouts; }

  const RigLinkCounters& counters() const noexcept { return counters_; }
  LatencyStats latency() const noexcept;
  const hr_description_report& description() const noexcept { return description_; }
  std::uint32_t host_sequence() const noexcept { return host_sequence_; }
  /// Command units the last MakeCommand sent.
  std::int16_t last_force_units() const noexcept { return last_force_units_; }

 private:
  static constexpr std::size_t kRing = 4096;       // send times kept, by sequence
  static constexpr std::size_t kBins = 2000;       // 10 µs bins up to 20 ms
  static constexpr double kBinUs = 10.0;

  hr_description_report description_;
  double meters_per_count_;
  std::uint16_t watchdog_timeout_ms_;
  hr_rx rx_;
  RigLinkCounters counters_;
  std::uint32_t host_sequence_ = 0;     // last sent
  std::uint32_t last_device_sequence_ = 0;
  std::uint32_t last_echo_ = 0;
  bool have_echo_ = false;
  std::uint32_t pending_ = 0;
  std::int16_t last_force_units_ = 0;
  std::array<std::int64_t, kRing> sent_ns_{};
  std::array<std::uint32_t, kRing> sent_seq_{};
  std::array<std::uint32_t, kBins + 1> histogram_{};
  std::uint64_t latency_count_ = 0;
  double latency_sum_us_ = 0.0, latency_min_us_ = 0.0, latency_max_us_ = 0.0;
};

/// hid://VID:PID[/SERIAL] or usb://VID:PID[/SERIAL] (hex VID/PID, e.g.
/// hid://1209:4852/EMU0001). VID:PID may be omitted (hid://, hid:///SERIAL)
/// for the rig's own IDs. Throws std::invalid_argument naming the bad part.
struct RigSelector {
  std::string scheme;  ///< "hid" or "usb"
  std::uint16_t vendor_id = 0;
  std::uint16_t product_id = 0;
  std::string serial;  ///< empty: the only attached rig
};
RigSelector ParseRigUri(const std::string& uri, const std::string& expected_scheme,
                        std::uint16_t default_product_id);
std::string FormatRigUri(const RigSelector& s);

}  // namespace hapticrig
