// RigLink: the host side of the protocol, independent of the byte mover.
#include "hapticrig/transport/rig_link.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <stdexcept>
#include <vector>

namespace hapticrig {
namespace {

hr_description_report Description() {
  hr_description_report d{};
  d.report_period_us = 1000;
  d.counts_per_m = 40000.0f;
  d.newtons_per_unit = 0.001f;
  d.max_force_units = 8000;
  std::strcpy(d.serial, "LINK");
  d.firmware_major = 2;
  d.firmware_minor = 1;
  return d;
}

std::vector<std::uint8_t> State(std::uint32_t seq, std::uint32_t echo, std::int32_t counts,
                                std::uint16_t status = 0, std::int32_t measured = 0) {
  hr_state_report s{};
  s.sequence = seq;
  s.echoed_host_sequence = echo;
  s.timestamp_us = seq * 1000u;
  s.encoder_counts = counts;
  s.status = status;
  s.measured_force_units = measured;
  std::vector<std::uint8_t> b(HR_REPORT_SIZE);
  EXPECT_EQ(hr_encode_state(&s, b.data()), HR_OK);
  return b;
}

TEST(RigLink, ConvertsCountsToQuantizedPositionAndUnitsToNewtons) {
  RigLink link(Description(), 50);
  DeviceSample s;
  const auto b = State(0, 0, -200, HR_STATUS_MEASURED_FORCE_VALID, 1500);
  ASSERT_EQ(link.OnReport(b.data(), b.size(), 0, &s), HR_OK);
  EXPECT_EQ(s.encoder_counts, -200);
  EXPECT_EQ(s.position_m, -200 * 25e-6);  // x̂ = Δ·counts, bit for bit
  EXPECT_NEAR(s.measured_force_N, 1.5, 1e-6);  // 1 mN as float32: 7 significant digits
  const auto c = State(1, 0, 0);
  ASSERT_EQ(link.OnReport(c.data(), c.size(), 0, &s), HR_OK);
  EXPECT_TRUE(std::isnan(s.measured_force_N));  // not measured
}

// A DESCRIPTION with the exact integer resolutions: x̂ and the force are the
// doubles a simulator of the same model computes (Δ = 52.5 µm is not a float32
// number of counts per metre, 1 mN is not a float32 number of newtons).
TEST(RigLink, UsesTheExactResolutionsWhenTheDescriptionGivesThem) {
  hr_description_report d = Description();
  d.counts_per_m = static_cast<float>(1.0 / 52.5e-6);
  d.picometres_per_count = 52'500'000;
  d.nanonewtons_per_unit = 1'000'000;
  RigLink link(d, 50);
  DeviceSample s;
  const auto b = State(0, 0, -12345, HR_STATUS_MEASURED_FORCE_VALID, 1500);
  ASSERT_EQ(link.OnReport(b.data(), b.size(), 0, &s), HR_OK);
  EXPECT_EQ(s.position_m, -12345 * 52.5e-6);
  EXPECT_EQ(s.measured_force_N, 1500 * 0.001);
  EXPECT_EQ(UnitsToForce(1234, d), 1234 * 0.001);
  DeviceInfo info;
  FillInfoFromDescription(d, &info);
  EXPECT_EQ(info.delta_m, 52.5e-6);
  EXPECT_EQ(info.force_resolution_N, 0.001);
  EXPECT_EQ(info.max_force_N, 8000 * 0.001);
  EXPECT_EQ(info.counts_per_m, 1e12 / 52'500'000);
  // Without them (an older firmware), the float32 fields as before.
  FillInfoFromDescription(Description(), &info);
  EXPECT_EQ(info.delta_m, 25e-6);
  EXPECT_EQ(info.force_resolution_N, static_cast<double>(0.001f));
}

TEST(RigLink, ForceConversionRoundsToCommandUnitsAndClamps) {
  const hr_description_report d = Description();
  EXPECT_EQ(ForceToUnits(1.2344, d), 1234);
  EXPECT_EQ(ForceToUnits(-1.2346, d), -1235);
  EXPECT_EQ(ForceToUnits(100.0, d), 8000);
  EXPECT_EQ(ForceToUnits(-100.0, d), -8000);
  EXPECT_EQ(ForceToUnits(NAN, d), 0);
  EXPECT_DOUBLE_EQ(UnitsToForce(1234, d), 1234 * static_cast<double>(0.001f));
}

TEST(RigLink, CommandsCarryIncrementingSequenceEchoAndWatchdog) {
  RigLink link(Description(), 75);
  DeviceSample s;
  const auto b = State(41, 0, 0);
  ASSERT_EQ(link.OnReport(b.data(), b.size(), 0, &s), HR_OK);
  std::uint8_t out[HR_REPORT_SIZE];
  link.MakeCommand(2.5, true, 0, out);
  link.OnCommandSent(true);
  hr_command_report c;
  ASSERT_EQ(hr_decode_command(out, sizeof out, &c), HR_OK);
  EXPECT_EQ(c.host_sequence, 1u);
  EXPECT_EQ(c.echoed_device_sequence, 41u);
  EXPECT_EQ(c.force_units, 2500);
  EXPECT_EQ(c.flags, HR_COMMAND_ENABLE);
  EXPECT_EQ(c.watchdog_timeout_ms, 75);
  link.MakeCommand(-50.0, false, 0, out);  // clamped, disabled
  ASSERT_EQ(hr_decode_command(out, sizeof out, &c), HR_OK);
  EXPECT_EQ(c.host_sequence, 2u);
  EXPECT_EQ(c.force_units, -8000);
  EXPECT_EQ(c.flags, 0);
}

// Two reports accepted before one Read: the newer is used, the older is stale.
TEST(RigLink, CountsStaleReportsAndKeepsTheAccountingIdentity) {
  RigLink link(Description(), 50);
  DeviceSample s;
  for (std::uint32_t seq : {0u, 1u, 2u}) {
    const auto b = State(seq, 0, static_cast<std::int32_t>(seq));
    link.OnReport(b.data(), b.size(), 0, &s);
  }
  link.MarkUsed();
  EXPECT_EQ(s.sequence, 2u);
  const auto gap = State(6, 0, 0);  // 3, 4, 5 lost
  link.OnReport(gap.data(), gap.size(), 0, &s);
  const std::vector<std::uint8_t> junk(3, 1);
  link.OnReport(junk.data(), junk.size(), 0, &s);
  link.MarkUsed();
  const RigLinkCounters& c = link.counters();
  EXPECT_EQ(c.reports_received, 5u);
  EXPECT_EQ(c.accepted, 4u);
  EXPECT_EQ(c.rejected_total, 1u);
  EXPECT_EQ(c.rejected[HR_ERR_SHORT], 1u);
  EXPECT_EQ(c.lost, 3u);
  EXPECT_EQ(c.samples_used, 2u);
  EXPECT_EQ(c.stale_drained, 2u);
  EXPECT_EQ(c.accepted, c.samples_used + c.stale_drained);
  EXPECT_NE(FormatCounters(c).find("received 5 reports (4 accepted, 1 rejected), 3 lost"),
            std::string::npos)
      << FormatCounters(c);
  EXPECT_NE(FormatCounters(c).find("short report: 1"), std::string::npos);
}

// Latency is the time from sending command k to the first report echoing k.
TEST(RigLink, MeasuresRoundTripFromCommandToItsEcho) {
  RigLink link(Description(), 50);
  DeviceSample s;
  std::uint8_t out[HR_REPORT_SIZE];
  const std::int64_t ms = 1000000;
  for (std::uint32_t k = 1; k <= 4; ++k) {
    link.MakeCommand(0.0, true, k * 10 * ms, out);
    link.OnCommandSent(true);
    const auto b = State(2 * k, k, 0);  // echoed (k) 300 µs later
    ASSERT_EQ(link.OnReport(b.data(), b.size(), k * 10 * ms + 300000, &s), HR_OK);
    const auto again = State(2 * k + 1, k, 0);  // the same echo again: not a new round trip
    link.OnReport(again.data(), again.size(), k * 10 * ms + 900000, &s);
  }
  const LatencyStats l = link.latency();
  EXPECT_EQ(l.count, 4u);
  EXPECT_DOUBLE_EQ(l.min_us, 300.0);
  EXPECT_DOUBLE_EQ(l.max_us, 300.0);
  EXPECT_DOUBLE_EQ(l.mean_us, 300.0);
  EXPECT_NEAR(l.p50_us, 300.0, 10.0);
  EXPECT_NE(FormatLatency(l).find("round trip over 4 commands: min 300 us"), std::string::npos)
      << FormatLatency(l);
  EXPECT_EQ(FormatLatency(LatencyStats{}), "round trip: no command was echoed");
}

TEST(RigLink, RefusesAWatchdogOutsideTheProtocolRange) {
  try {
    RigLink link(Description(), 0);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "watchdog timeout must be in [1, 1000] ms, got 0 ms");
  }
}

TEST(RigUri, ParsesVidPidAndSerial) {
  RigSelector s = ParseRigUri("hid://1209:4852/EMU0001", "hid", HR_USB_PID_HID);
  EXPECT_EQ(s.vendor_id, 0x1209);
  EXPECT_EQ(s.product_id, 0x4852);
  EXPECT_EQ(s.serial, "EMU0001");
  EXPECT_EQ(FormatRigUri(s), "hid://1209:4852/EMU0001");
  s = ParseRigUri("usb://", "usb", HR_USB_PID_VENDOR);  // the rig's own IDs, any serial
  EXPECT_EQ(FormatRigUri(s), "usb://1209:4853");
  s = ParseRigUri("hid:///SN9", "hid", HR_USB_PID_HID);
  EXPECT_EQ(FormatRigUri(s), "hid://1209:4852/SN9");
  s = ParseRigUri("hid://16C0:05df", "hid", HR_USB_PID_HID);
  EXPECT_EQ(FormatRigUri(s), "hid://16c0:05df");
}

TEST(RigUri, BadPartsAreNamed) {
  auto message = [](const std::string& uri, const std::string& scheme) {
    try {
      ParseRigUri(uri, scheme, 0x4852);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message("usb://1209:4852", "hid"),
            "device URI 'usb://1209:4852' must start with 'hid://' (example: "
            "hid://1209:4852/SERIAL)");
  EXPECT_EQ(message("hid://12G9:4852", "hid"),
            "device URI 'hid://12G9:4852': vendor ID must be 1-4 hex digits, got '12G9' "
            "(example: hid://1209:4852/SERIAL)");
  EXPECT_EQ(message("hid://1209", "hid"),
            "device URI 'hid://1209': expected VID:PID in hex, got '1209' (example: "
            "hid://1209:4852)");
  EXPECT_EQ(message("hid://1209:4852/", "hid"),
            "device URI 'hid://1209:4852/': serial must be 1-16 characters without '/', got ''");
}

}  // namespace
}  // namespace hapticrig
