#include "hapticrig/transport/rig_link.h"

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

#include "hapticrig/common/check.h"

namespace hapticrig {

std::string FormatCounters(const RigLinkCounters& c) {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "sent %" PRIu64 " commands (%" PRIu64 " failed), received %" PRIu64
                " reports (%" PRIu64 " accepted, %" PRIu64 " rejected), %" PRIu64
                " lost, %" PRIu64 " stale drained, %" PRIu64 " used, %" PRIu64 " read timeouts",
                c.commands_sent, c.commands_failed, c.reports_received, c.accepted,
                c.rejected_total, c.lost, c.stale_drained, c.samples_used, c.read_timeouts);
  std::string s = buf;
  for (int r = 1; r < HR_REASON_COUNT; ++r) {
    if (c.rejected[r] == 0) continue;
    std::snprintf(buf, sizeof buf, "; %s: %" PRIu64, hr_reason_name(static_cast<hr_reason>(r)),
                  c.rejected[r]);
    s += buf;
  }
  return s;
}

std::string FormatDiagnostics(const char* last_error, const RigLink* link) {
  std::string s = last_error;
  if (link != nullptr) {
    if (!s.empty()) s += "; ";
    s += FormatCounters(link->counters());
  }
  return s;
}

std::string FormatLatency(const LatencyStats& s) {
  if (s.count == 0) return "round trip: no command was echoed";
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "round trip over %" PRIu64
                " commands: min %.0f us, mean %.0f us, p50 %.0f us, p99 %.0f us, max %.0f us",
                s.count, s.min_us, s.mean_us, s.p50_us, s.p99_us, s.max_us);
  return buf;
}

std::int16_t ForceToUnits(double force_N, const hr_description_report& d) noexcept {
  if (!std::isfinite(force_N)) return 0;
  const double max = d.max_force_units;
  const double units = std::round(force_N / hr_newtons_per_unit(&d));
  return static_cast<std::int16_t>(std::clamp(units, -max, max));
}

double UnitsToForce(std::int32_t units, const hr_description_report& d) noexcept {
  return units * hr_newtons_per_unit(&d);
}

void FillInfoFromDescription(const hr_description_report& d, DeviceInfo* info) {
  info->serial = d.serial;
  info->firmware_version = std::to_string(d.firmware_major) + "." +
                           std::to_string(d.firmware_minor) + "." +
                           std::to_string(d.firmware_patch);
  info->delta_m = hr_metres_per_count(&d);
  info->counts_per_m = d.picometres_per_count != 0u ? 1e12 / d.picometres_per_count
                                                    : static_cast<double>(d.counts_per_m);
  info->force_resolution_N = hr_newtons_per_unit(&d);
  info->max_force_N = static_cast<double>(d.max_force_units) * info->force_resolution_N;
  info->period_s = d.report_period_us * 1e-6;
}

RigLink::RigLink(const hr_description_report& description, std::uint16_t watchdog_timeout_ms)
    : description_(description),
      meters_per_count_(hr_metres_per_count(&description)),
      watchdog_timeout_ms_(watchdog_timeout_ms) {
  if (watchdog_timeout_ms < HR_WATCHDOG_MS_MIN || watchdog_timeout_ms > HR_WATCHDOG_MS_MAX) {
    ThrowInvalid("watchdog timeout must be in [", HR_WATCHDOG_MS_MIN, ", ", HR_WATCHDOG_MS_MAX,
                 "] ms, got ", watchdog_timeout_ms, " ms");
  }
  hr_rx_init(&rx_);
}

hr_reason RigLink::OnReport(const std::uint8_t* buf, std::size_t len, std::int64_t now_ns,
                            DeviceSample* out) noexcept {
  hr_state_report s;
  const hr_reason r = hr_rx_state(&rx_, buf, len, &s);
  counters_.reports_received = rx_.counters.received;
  counters_.accepted = rx_.counters.accepted;
  counters_.rejected_total = rx_.counters.rejected_total;
  for (int i = 0; i < HR_REASON_COUNT; ++i) counters_.rejected[i] = rx_.counters.rejected[i];
  counters_.lost = rx_.counters.lost;
  if (r != HR_OK) return r;

  ++pending_;
  last_device_sequence_ = s.sequence;
  // Latency: the first report echoing a newer command closes that command's round trip.
  const std::uint32_t e = s.echoed_host_sequence;
  if (e != 0 && (!have_echo_ || static_cast<std::int32_t>(e - last_echo_) > 0)) {
    have_echo_ = true;
    last_echo_ = e;
    const std::size_t slot = e % kRing;
    if (sent_seq_[slot] == e) {
      const double us = static_cast<double>(now_ns - sent_ns_[slot]) * 1e-3;
      const std::size_t bin =
          std::min<std::size_t>(kBins, static_cast<std::size_t>(std::max(0.0, us) / kBinUs));
      ++histogram_[bin];
      if (latency_count_ == 0 || us < latency_min_us_) latency_min_us_ = us;
      if (latency_count_ == 0 || us > latency_max_us_) latency_max_us_ = us;
      latency_sum_us_ += us;
      ++latency_count_;
    }
  }
  out->encoder_counts = s.encoder_counts;
  out->position_m = static_cast<double>(s.encoder_counts) * meters_per_count_;
  out->device_time_us = static_cast<std::int64_t>(s.timestamp_us);
  out->sequence = s.sequence;
  out->echoed_sequence = s.echoed_host_sequence;
  out->measured_force_N = (s.status & HR_STATUS_MEASURED_FORCE_VALID)
                              ? UnitsToForce(s.measured_force_units, description_)
                              : std::numeric_limits<double>::quiet_NaN();
  out->status_flags = s.status;
  return HR_OK;
}

void RigLink::MarkUsed() noexcept {
  if (pending_ == 0) return;
  counters_.stale_drained += pending_ - 1;
  ++counters_.samples_used;
  pending_ = 0;
}

void RigLink::MakeCommand(double force_N, bool enable, std::int64_t now_ns,
                          std::uint8_t out[HR_REPORT_SIZE]) noexcept {
  hr_command_report c;
  c.flags = enable ? HR_COMMAND_ENABLE : 0u;
  c.host_sequence = ++host_sequence_;
  c.echoed_device_sequence = last_device_sequence_;
  c.force_units = ForceToUnits(force_N, description_);
  c.watchdog_timeout_ms = watchdog_timeout_ms_;
  last_force_units_ = c.force_units;
  const hr_reason r = hr_encode_command(&c, out);
  HR_DEMAND(r == HR_OK);  // every field was range-checked above
  const std::size_t slot = c.host_sequence % kRing;
  sent_seq_[slot] = c.host_sequence;
  sent_ns_[slot] = now_ns;
}

void RigLink::OnCommandSent(bool ok) noexcept {
  if (ok) {
    ++counters_.commands_sent;
  } else {
    ++counters_.commands_failed;
    sent_seq_[host_sequence_ % kRing] = 0;  // never echoed
  }
}

LatencyStats RigLink::latency() const noexcept {
  LatencyStats s;
  s.count = latency_count_;
  if (latency_count_ == 0) return s;
  s.min_us = latency_min_us_;
  s.max_us = latency_max_us_;
  s.mean_us = latency_sum_us_ / static_cast<double>(latency_count_);
  auto percentile = [&](double q) {
    const double target = q * static_cast<double>(latency_count_);
    std::uint64_t acc = 0;
    for (std::size_t i = 0; i <= kBins; ++i) {
      acc += histogram_[i];
      if (static_cast<double>(acc) >= target) {
        return std::clamp((static_cast<double>(i) + 0.5) * kBinUs, s.min_us, s.max_us);
      }
    }
    return s.max_us;
  };
  s.p50_us = percentile(0.50);
  s.p99_us = percentile(0.99);
  return s;
}

namespace {
std::uint16_t ParseHex16(const std::string& text, const char* what, const std::string& uri) {
  if (text.empty() || text.size() > 4 ||
      text.find_first_not_of("0123456789abcdefABCDEF") != std::string::npos) {
    ThrowInvalid("device URI '", uri, "': ", what, " must be 1-4 hex digits, got '", text,
                 "' (example: hid://1209:4852/SERIAL)");
  }
  return static_cast<std::uint16_t>(std::stoul(text, nullptr, 16));
}
}  // namespace

RigSelector ParseRigUri(const std::string& uri, const std::string& expected_scheme,
                        std::uint16_t default_product_id) {
  const std::string prefix = expected_scheme + "://";
  if (uri.compare(0, prefix.size(), prefix) != 0) {
    ThrowInvalid("device URI '", uri, "' must start with '", prefix,
                 "' (example: ", prefix, "1209:4852/SERIAL)");
  }
  RigSelector s;
  s.scheme = expected_scheme;
  s.vendor_id = HR_USB_VID;
  s.product_id = default_product_id;
  std::string rest = uri.substr(prefix.size());
  const std::size_t slash = rest.find('/');
  const std::string ids = rest.substr(0, slash);
  if (slash != std::string::npos) {
    s.serial = rest.substr(slash + 1);
    if (s.serial.empty() || s.serial.find('/') != std::string::npos ||
        s.serial.size() > HR_SERIAL_LEN) {
      ThrowInvalid("device URI '", uri, "': serial must be 1-", HR_SERIAL_LEN,
                   " characters without '/', got '", s.serial, "'");
    }
  }
  if (!ids.empty()) {
    const std::size_t colon = ids.find(':');
    if (colon == std::string::npos) {
      ThrowInvalid("device URI '", uri, "': expected VID:PID in hex, got '", ids,
                   "' (example: ", prefix, "1209:4852)");
    }
    s.vendor_id = ParseHex16(ids.substr(0, colon), "vendor ID", uri);
    s.product_id = ParseHex16(ids.substr(colon + 1), "product ID", uri);
  }
  return s;
}

std::string FormatRigUri(const RigSelector& s) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s://%04x:%04x", s.scheme.c_str(), s.vendor_id, s.product_id);
  std::string out = buf;
  if (!s.serial.empty()) out += "/" + s.serial;
  return out;
}

}  // namespace hapticrig
