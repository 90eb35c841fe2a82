// The compiled ATmega32u4 firmware on simavr, driven directly by the harness
// (USB host through simavr's controller ioctls, plant at the pins). What the
// binary does on the bus and at its pins, and what it costs in cycles.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "avr_rig.h"
#include "hapticrig_protocol.h"

namespace hapticrig::testing {
namespace {

DeviceModel RigModel() {
  DeviceModel m;
  m.m_kg = 0.1;
  m.b_Ns_per_m = 0.5;
  m.c_N = 0.02;
  m.delta_m = 25e-6;
  m.T_s = 0.001;
  m.td_s = 0.0;
  m.max_force_N = 8.0;
  m.name = "avr";
  m.Validate();
  return m;
}

AvrRig::Options RigOptions(double x0_m = 0.0) {
  AvrRig::Options o;
  o.elf_path = HAPTICRIG_AVR_ELF;
  o.x0_m = x0_m;
  return o;
}

std::array<std::uint8_t, HR_REPORT_SIZE> Command(std::uint32_t seq, std::int16_t units,
                                                 std::uint16_t watchdog_ms = 50,
                                                 std::uint8_t flags = HR_COMMAND_ENABLE) {
  hr_command_report c{};
  c.flags = flags;
  c.host_sequence = seq;
  c.force_units = units;
  c.watchdog_timeout_ms = watchdog_ms;
  std::array<std::uint8_t, HR_REPORT_SIZE> out{};
  EXPECT_EQ(hr_encode_command(&c, out.data()), HR_OK);
  return out;
}

TEST(AvrFirmware, EnumeratesAsTheHidRigWithTheProtocolsReportDescriptor) {
  AvrRig rig(RigModel(), RigOptions());
  const AvrRig::Identity& id = rig.identity();
  EXPECT_EQ(id.vid, HR_USB_VID);
  EXPECT_EQ(id.pid, HR_USB_PID_HID);
  EXPECT_EQ(id.manufacturer, "hapticrig");
  EXPECT_EQ(id.product, "haptic rig (ATmega32u4)");
  EXPECT_EQ(id.serial, "AVR32U4-0001");
  ASSERT_EQ(id.report_descriptor.size(), HR_HID_REPORT_DESCRIPTOR_SIZE);
  EXPECT_EQ(std::memcmp(id.report_descriptor.data(), hr_hid_report_descriptor,
                        HR_HID_REPORT_DESCRIPTOR_SIZE),
            0);
  std::uint8_t d[HR_REPORT_SIZE];
  ASSERT_TRUE(rig.ReadDescription(d));
  hr_description_report desc{};
  ASSERT_EQ(hr_decode_description(d, sizeof d, &desc), HR_OK);
  EXPECT_EQ(desc.report_period_us, 1000u);
  EXPECT_FLOAT_EQ(desc.counts_per_m, 40000.0f);
  EXPECT_FLOAT_EQ(desc.newtons_per_unit, 0.001f);
  EXPECT_EQ(desc.max_force_units, 8000u);
  EXPECT_STREQ(desc.serial, "AVR32U4-0001");
}

}  // namespace
}  // namespace hapticrig::testing

namespace hapticrig::testing {
namespace {

hr_state_report Decode(const AvrRig::Report& r) {
  hr_state_report s{};
  EXPECT_EQ(hr_decode_state(r.data(), r.size(), &s), HR_OK);
  return s;
}

// Force at the H-bridge pins: duty = round(|u| * 799 / 8000) of TOP 799 and
// DIR from the sign, so the force is the command quantized to 8 N / 799 =
// 10.01 mN; a command beyond 8 N is clamped and flagged.
TEST(AvrFirmware, ForceAtThePinsIsTheCommandQuantizedToThePwmStep) {
  AvrRig rig(RigModel(), RigOptions());
  AvrRig::Report r;
  ASSERT_TRUE(rig.RunUntilState(&r));  // the report queued since configuration
  ASSERT_TRUE(rig.RunUntilState(&r));  // a fresh one: the next command lands early in a tick
  const double step_N = 8.0 / 799.0;
  std::uint32_t seq = 0;
  std::uint64_t latency_max = 0, latency_sum = 0;
  int changes = 0;
  std::int16_t previous = 0;
  for (const std::int16_t units : {0, 1, 6, 2000, -2000, 7999, -8000, 123}) {
    const auto c = Command(++seq, units);
    ASSERT_TRUE(rig.WriteCommand(c.data(), c.size()));
    if (std::lround(std::abs(units) * 799.0 / 8000.0) != std::lround(std::abs(previous) * 799.0 / 8000.0)) {
      const long want = std::lround(std::abs(units) * 799.0 / 8000.0);
      const std::uint64_t cycles =
          rig.RunUntilPins([want](const AvrRig::Pins& p) { return p.pwm_duty == want; }, 16000);
      ASSERT_LE(cycles, 16000u) << units;
      latency_max = std::max(latency_max, cycles);
      latency_sum += cycles;
      ++changes;
    }
    previous = units;
    ASSERT_TRUE(rig.RunUntilState(&r));
    const hr_state_report s = Decode(r);
    EXPECT_EQ(s.echoed_host_sequence, seq);
    EXPECT_TRUE(s.status & HR_STATUS_FORCE_ENABLED);
    EXPECT_FALSE(s.status & HR_STATUS_FORCE_SATURATED);
    const AvrRig::Pins p = rig.pins();
    EXPECT_TRUE(p.pwm_enabled);
    EXPECT_EQ(p.pwm_top, 799);
    EXPECT_EQ(p.pwm_duty, std::lround(std::abs(units) * 799.0 / 8000.0)) << units;
    EXPECT_NEAR(p.force_N, units * 0.001, step_N / 2 + 1e-12) << units;
    if (units != 0) {
      EXPECT_EQ(p.dir_positive, units > 0);
    }
    EXPECT_EQ(rig.firmware().output_units, units);
  }
  std::printf("COMMAND written to the OUT endpoint -> new PWM duty: %.0f cycles mean, %llu max "
              "(%.0f us)\n",
              static_cast<double>(latency_sum) / changes,
              static_cast<unsigned long long>(latency_max), latency_max / 16.0);
  const auto over = Command(++seq, 9000);
  ASSERT_TRUE(rig.WriteCommand(over.data(), over.size()));
  ASSERT_TRUE(rig.RunUntilState(&r));
  EXPECT_TRUE(Decode(r).status & HR_STATUS_FORCE_SATURATED);
  EXPECT_EQ(rig.pins().pwm_duty, 799);
  EXPECT_EQ(rig.firmware().output_units, 8000);
  // A bad CRC changes nothing and is counted by the firmware's receiver.
  auto bad = Command(++seq, -3000);
  bad[20] ^= 1;
  ASSERT_TRUE(rig.WriteCommand(bad.data(), bad.size()));
  ASSERT_TRUE(rig.RunUntilState(&r));
  EXPECT_EQ(rig.pins().pwm_duty, 799);
  EXPECT_EQ(rig.firmware().commands.rejected[HR_ERR_CHECKSUM], 1u);
  EXPECT_EQ(rig.firmware().commands.accepted, seq - 1);
  // E-stop input (PD4 high): zero at once, flagged.
  rig.SetEmergencyStop(true);
  ASSERT_TRUE(rig.RunUntilState(&r));
  EXPECT_TRUE(Decode(r).status & HR_STATUS_EMERGENCY_STOP);
  EXPECT_EQ(rig.pins().pwm_duty, 0);
}

// The watchdog (portable logic, run at every 1 ms tick) zeroes the PWM in the
// first tick after the timeout: reaction in (timeout, timeout + 1 ms] plus
// the tick's own processing (it may wait behind a command being decoded).
// 0.1 N on the free 0.1 kg plant: it drifts slowly, the encoder stays calm.
TEST(AvrFirmware, WatchdogZeroesThePwmWithinOneTickOfTheTimeout) {
  AvrRig rig(RigModel(), RigOptions());
  AvrRig::Report r;
  ASSERT_TRUE(rig.RunUntilState(&r));
  double worst_us = 0.0, best_us = 1e9;
  std::uint32_t seq = 0;
  for (const std::uint16_t timeout_ms : {5, 20, 50}) {
    for (int phase = 0; phase < 4; ++phase) {
      rig.RunFor(250u * phase, nullptr);  // the command lands at 4 phases of the tick
      const auto c = Command(++seq, 100, timeout_ms);
      ASSERT_TRUE(rig.WriteCommand(c.data(), c.size()));
      const std::uint64_t t0 = rig.last_command_cycle();
      ASSERT_NE(rig.RunUntilPins([](const AvrRig::Pins& p) { return p.pwm_duty != 0; }, 16000), 16001u);
      rig.RunUntilPins([](const AvrRig::Pins& p) { return p.pwm_duty == 0; },
                       (timeout_ms + 3) * 16000ull, 8);
      const double reaction_us = (rig.cycles() - t0) / 16.0 - timeout_ms * 1000.0;
      EXPECT_GT(reaction_us, 0.0) << timeout_ms << " ms, phase " << phase;
      EXPECT_LE(reaction_us, 1500.0) << timeout_ms << " ms, phase " << phase;
      EXPECT_TRUE(rig.firmware().watchdog_tripped);
      worst_us = std::max(worst_us, reaction_us);
      best_us = std::min(best_us, reaction_us);
    }
  }
  std::printf("watchdog reaction after the timeout: %.1f .. %.1f us (PWM duty to 0)\n", best_us,
              worst_us);
}

// Quadrature edges on INT0/INT1 while the host streams a command every 1 ms
// (the USB interrupt copying each 64-byte packet is the longest time edges
// wait; two edges inside it count as a double step in the last direction):
// every edge is counted at one transition per 800 cycles (20 kHz: 0.5 m/s at
// 25 um, over twice the fastest motion of the session tests), and the sweep
// prints where counting first fails.
TEST(AvrFirmware, EncoderCountsEveryEdgeAt20kHzWhileCommandsStream) {
  AvrRig rig(RigModel(), RigOptions());
  AvrRig::Report r;
  ASSERT_TRUE(rig.RunUntilState(&r));
  std::uint32_t seq = 0;
  std::uint32_t fastest_exact = 0;
  for (const std::uint32_t interval : {1600u, 800u, 400u, 240u, 160u, 120u, 80u}) {
    ASSERT_TRUE(rig.RunUntilState(&r));
    const std::int64_t before = Decode(r).encoder_counts;
    constexpr std::int64_t kEdges = 2000;
    rig.PushEncoder(kEdges, interval);
    const int periods = static_cast<int>(kEdges * interval / 16000 + 3);
    for (int k = 0; k < periods; ++k) {
      const auto c = Command(++seq, 0);  // 0 N: the plant stays put
      ASSERT_TRUE(rig.WriteCommand(c.data(), c.size()));
      ASSERT_TRUE(rig.RunUntilState(&r));
    }
    const std::int64_t got = Decode(r).encoder_counts - before;
    const bool exact = got == kEdges;
    std::printf("edge every %4u cycles (%5.1f kHz, %.2f m/s at 25 um), commands streaming: %s "
                "(%+lld)\n",
                interval, 16000.0 / interval, 16e6 / interval * 25e-6, exact ? "exact" : "MISSED",
                static_cast<long long>(got - kEdges));
    if (interval >= 800u) {
      EXPECT_TRUE(exact) << interval;
    }
    if (!exact) break;
    fastest_exact = interval;
    rig.PushEncoder(-got, 1600);  // back where it was, slowly, before the next train
    rig.RunFor(static_cast<std::uint64_t>(kEdges) * 1600 / AvrRig::kCyclesPerUs + 3000, nullptr);
  }
  std::printf("fastest exact edge train: one edge every %u cycles\n", fastest_exact);
}

}  // namespace
}  // namespace hapticrig::testing

namespace hapticrig::testing {
namespace {

// The vendor-class build (HAPTICRIG_AVR_USB_CLASS=vendor) of the same
// sources: 1209:4853 with one vendor interface (class 0xFF, no HID
// descriptor) and the protocol's interrupt endpoints IN 0x81 / OUT 0x02 of
// 64 bytes every frame; the DESCRIPTION is the vendor request GET_DESCRIPTION
// (0xC1, 0x01); COMMAND and STATE are the same bytes as on the HID rig, and a
// command reaches the PWM as fast.
TEST(AvrFirmware, VendorClassBuildIsTheUsbRigWithTheSameProtocol) {
  AvrRig::Options o = RigOptions();
  o.elf_path = HAPTICRIG_AVR_VENDOR_ELF;
  AvrRig rig(RigModel(), o);
  const AvrRig::Identity& id = rig.identity();
  EXPECT_EQ(id.vid, HR_USB_VID);
  EXPECT_EQ(id.pid, HR_USB_PID_VENDOR);
  EXPECT_TRUE(rig.vendor_class());
  EXPECT_EQ(id.product, "haptic rig (ATmega32u4, vendor)");
  EXPECT_EQ(id.serial, "USB0001");
  EXPECT_TRUE(id.report_descriptor.empty());
  const std::vector<std::uint8_t> config = {
      9, 2, 32, 0, 1, 1, 0, 0x80, 50,                // configuration, 32 bytes in all
      9, 4, 0, 0, 2, 0xFF, 0, 0, 0,                  // interface 0: vendor class, 2 endpoints
      7, 5, HR_USB_EP_STATE_IN, 3, 64, 0, 1,         // interrupt IN 0x81, 64 B, 1 ms
      7, 5, HR_USB_EP_COMMAND_OUT, 3, 64, 0, 1};     // interrupt OUT 0x02, 64 B, 1 ms
  EXPECT_EQ(id.configuration, config);
  std::uint8_t d[HR_REPORT_SIZE];
  ASSERT_TRUE(rig.ReadDescription(d));
  hr_description_report desc{};
  ASSERT_EQ(hr_decode_description(d, sizeof d, &desc), HR_OK);
  EXPECT_STREQ(desc.serial, "USB0001");
  EXPECT_EQ(desc.max_force_units, 8000u);

  AvrRig::Report r;
  ASSERT_TRUE(rig.RunUntilState(&r));
  ASSERT_TRUE(rig.RunUntilState(&r));
  rig.ResetMetrics();
  std::uint64_t latency_max = 0, latency_sum = 0;
  std::uint32_t seq = 0;
  for (const std::int16_t units : {2000, -2000, 4000, 123}) {
    const auto c = Command(++seq, units);
    ASSERT_TRUE(rig.WriteCommand(c.data(), c.size()));
    const long want = std::lround(std::abs(units) * 799.0 / 8000.0);
    const std::uint64_t cycles =
        rig.RunUntilPins([want](const AvrRig::Pins& p) { return p.pwm_duty == want; }, 16000);
    ASSERT_LE(cycles, 16000u) << units;
    latency_max = std::max(latency_max, cycles);
    latency_sum += cycles;
    ASSERT_TRUE(rig.RunUntilState(&r));
    const hr_state_report s = Decode(r);
    EXPECT_EQ(s.echoed_host_sequence, seq);
    EXPECT_TRUE(s.status & HR_STATUS_FORCE_ENABLED);
    EXPECT_EQ(rig.pins().dir_positive, units > 0);
  }
  const AvrRig::Metrics& m = rig.metrics();
  std::printf("vendor-class build: COMMAND -> new PWM duty %.0f cycles mean, %llu max (%.0f us); "
              "tick %.0f cycles mean, %llu max of 16000; stack margin %lld B\n",
              static_cast<double>(latency_sum) / 4, static_cast<unsigned long long>(latency_max),
              latency_max / 16.0, m.ticks ? static_cast<double>(m.tick_cycles_sum) / m.ticks : 0.0,
              static_cast<unsigned long long>(m.tick_cycles_max),
              static_cast<long long>(rig.stack_margin_bytes()));
  EXPECT_LT(m.tick_cycles_max, 16000u);
}

}  // namespace
}  // namespace hapticrig::testing
