// End-to-end: HidDevice -> hidapi (hidraw backend) -> emulated /dev/hidraw0
// (umockdev) -> reference firmware logic (rig/firmware) -> simulated plant.
// Runs under umockdev-wrapper (see CMakeLists.txt beside this file).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>
#include <vector>

#include "emulated_hid_rig.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/loop/loop_core.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/plant/plant.h"
#include "hapticrig/transport/hardware_transports.h"
#include "hapticrig/transport/hid_device.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

using testing::EmulatedHidRig;
using testing::EmulatedPlant;
using testing::EmulatedRigModel;
using testing::EmulatedRigTestLaw;
using testing::PlantBehindEncoder;
using Clock = std::chrono::steady_clock;

// A light, damped device with Coulomb friction, 25 µm encoder and a
// one-sample actuator delay; the emulated rig's description matches it
// (40000 counts/m, 1 mN per command unit, 8 N clamp).
constexpr double kX0 = 0.005;  // initial displacement [m]

struct PlantHolder : PlantBehindEncoder {
  explicit PlantHolder(const DeviceModel& model) : PlantBehindEncoder(model, kX0) {}
};

// The rig's command quantization (1 mN units, 8 N clamp), applied on the sim
// path so both paths drive their plants with the same forces.
class CommandQuantizer final : public ForceFilter {
 public:
  explicit CommandQuantizer(const hr_description_report& d) : d_(d) {}
  double Filter(const DeviceSample&, double law_force_N, std::uint32_t*) noexcept override {
    return UnitsToForce(ForceToUnits(law_force_N, d_), d_);
  }

 private:
  hr_description_report d_;
};

void SleepUntil(Clock::time_point t) { std::this_thread::sleep_until(t); }

TEST(HidEmulated, EnumerationFindsTheRigWithItsSerialAndStrings) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig rig({}, holder.Emulated());
  const auto rigs = EnumerateHidRigs();
  ASSERT_EQ(rigs.size(), 1u);
  EXPECT_EQ(rigs[0].path, "/dev/hidraw0");
  EXPECT_EQ(rigs[0].vendor_id, 0x1209);
  EXPECT_EQ(rigs[0].product_id, 0x4852);
  EXPECT_EQ(rigs[0].serial, "EMU0001");
  EXPECT_EQ(rigs[0].uri, "hid://1209:4852/EMU0001");
  EXPECT_EQ(rigs[0].manufacturer, "hapticrig");
  // Another product ID enumerates nothing.
  EXPECT_TRUE(EnumerateHidRigs(0x1209, 0x0001).empty());
}

// What `hapticrig devices` prints comes from this listing.
TEST(HidEmulated, ListAttachedRigsDescribesTheEmulatedRig) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig rig({}, holder.Emulated());
  std::vector<std::string> problems;
  const auto rigs = ListAttachedRigs(&problems);
  std::vector<AttachedRig> hid;
  for (const auto& r : rigs) {
    if (r.info.kind == "hid") hid.push_back(r);
  }
  ASSERT_EQ(hid.size(), 1u);
  EXPECT_EQ(hid[0].error, "");
  EXPECT_EQ(hid[0].path, "/dev/hidraw0");
  EXPECT_EQ(hid[0].info.uri, "hid://1209:4852/EMU0001");
  EXPECT_EQ(hid[0].info.name, "hapticrig hapticrig haptic rig (emulated)");
  EXPECT_EQ(hid[0].info.firmware_version, "1.0.0");
  EXPECT_DOUBLE_EQ(hid[0].info.counts_per_m, 40000.0);
  EXPECT_NEAR(hid[0].info.max_force_N, 8.0, 1e-6);
}

TEST(HidEmulated, ConfigureReadsTheDescriptionFeatureReport) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig rig({}, holder.Emulated());
  HidDevice dev("hid://1209:4852/EMU0001");
  dev.Configure();
  const DeviceInfo info = dev.Info();
  EXPECT_EQ(info.kind, "hid");
  EXPECT_EQ(info.uri, "hid://1209:4852/EMU0001");
  EXPECT_EQ(info.serial, "EMU0001");
  EXPECT_EQ(info.firmware_version, "1.0.0");
  EXPECT_DOUBLE_EQ(info.counts_per_m, 40000.0);
  EXPECT_NEAR(info.max_force_N, 8.0, 1e-6);
  EXPECT_DOUBLE_EQ(info.period_s, 0.001);
  EXPECT_EQ(rig.stats().feature_reads, 1u);
  dev.Shutdown();
}

TEST(HidEmulated, SerialThatIsNotAttachedIsAClearError) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig rig({}, holder.Emulated());
  HidDevice dev("hid://1209:4852/NOPE");
  try {
    dev.Configure();
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no rig hid://1209:4852/NOPE is attached (attached: "
                                         "hid://1209:4852/EMU0001)"),
              std::string::npos)
        << e.what();
  }
}

// The acceptance session: 2 s at 1 kHz through hidapi, the emulated device
// answering each command with the firmware logic and the plant. The sampled
// loop is the same as a lockstep SimDevice run of the same scene (same plant,
// same one-sample delay, same 1 mN command quantization), so encoder counts
// and law forces must agree exactly, sample for sample.
TEST(HidEmulated, TwoSecondSessionMatchesTheSimTransportSampleForSample) {
  const DeviceModel model = EmulatedRigModel();
  constexpr int kTicks = 2000;

  // Reference: the sim transport in lockstep.
  SimDeviceOptions sim_options;
  sim_options.x0_m = kX0;
  SimDevice sim(model, sim_options);
  SpringDamperLaw sim_law(EmulatedRigTestLaw());
  CommandQuantizer quantizer(EmulatedHidRig::DefaultDescription());
  LoopCore sim_loop(sim, sim_law, &quantizer);
  sim.Configure();
  sim.Activate();
  std::vector<TickRecord> ref(kTicks);
  for (int i = 0; i < kTicks; ++i) ASSERT_EQ(sim_loop.Tick(&ref[i]), IoStatus::kOk);

  // Emulated rig, paced at 1 kHz by absolute deadlines.
  PlantHolder holder(model);
  EmulatedHidRig rig({}, holder.Emulated());
  HidDeviceOptions options;
  options.read_timeout_ms = 20;
  HidDevice dev("hid://1209:4852/EMU0001", options);
  SpringDamperLaw law(EmulatedRigTestLaw());
  LoopCore loop(dev, law);
  dev.Configure();
  dev.Activate();
  rig.Start();
  std::vector<TickRecord> hid;
  hid.reserve(kTicks);
  int timeouts = 0;
  Clock::time_point next = Clock::now();
  const Clock::time_point start = next;
  for (int slot = 0; slot < kTicks + 200 && static_cast<int>(hid.size()) < kTicks; ++slot) {
    next += std::chrono::microseconds(1000);
    TickRecord r;
    const IoStatus s = loop.Tick(&r);
    if (s == IoStatus::kTimeout) {
      ++timeouts;
    } else {
      ASSERT_EQ(s, IoStatus::kOk) << ToString(s) << ": " << dev.last_error();
      hid.push_back(r);
    }
    SleepUntil(next);
  }
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
  ASSERT_EQ(static_cast<int>(hid.size()), kTicks);

  // Collect the report answering the last command, then account.
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  DeviceSample last;
  const IoStatus final_read = dev.Read(&last);
  ASSERT_EQ(final_read, IoStatus::kOk);
  const RigLinkCounters c = dev.counters();
  const EmulatedHidRig::Stats d = rig.stats();
  std::printf("emulated hid session: %d ticks in %.3f s, %d read timeouts\n", kTicks, elapsed_s,
              timeouts);
  std::printf("host:   %s\n", FormatCounters(c).c_str());
  std::printf("device: %u STATE sent (%u undelivered), %u COMMAND received, %u accepted, %u "
              "rejected, %u lost\n",
              d.states_sent, d.states_not_delivered, d.commands.received, d.commands.accepted,
              d.commands.rejected_total, d.commands.lost);
  std::printf("command to echo seen by the next 1 kHz tick: %s\n",
              FormatLatency(dev.latency()).c_str());

  // Every report accounted for, both directions.
  EXPECT_EQ(c.commands_sent, static_cast<std::uint64_t>(kTicks));
  EXPECT_EQ(c.commands_failed, 0u);
  EXPECT_EQ(d.commands.received, c.commands_sent);
  EXPECT_EQ(d.commands.accepted, c.commands_sent);
  EXPECT_EQ(d.commands.rejected_total, 0u);
  EXPECT_EQ(d.states_sent, static_cast<std::uint32_t>(kTicks + 1));  // STATE 0 + one per command
  EXPECT_EQ(d.states_not_delivered, 0u);
  EXPECT_EQ(c.reports_received, d.states_sent);
  EXPECT_EQ(c.accepted + c.rejected_total, c.reports_received);
  EXPECT_EQ(c.rejected_total, 0u);
  EXPECT_EQ(c.lost, 0u);
  EXPECT_EQ(c.accepted, c.samples_used + c.stale_drained);
  EXPECT_EQ(c.read_timeouts, static_cast<std::uint64_t>(timeouts));
  EXPECT_EQ(last.sequence, static_cast<std::uint32_t>(kTicks));
  EXPECT_EQ(last.echoed_sequence, static_cast<std::uint32_t>(kTicks));
  EXPECT_EQ(dev.latency().count, static_cast<std::uint64_t>(kTicks));

  // Same trajectory, sample for sample.
  int moved = 0;
  for (int i = 0; i < kTicks; ++i) {
    ASSERT_EQ(hid[i].sample.encoder_counts, ref[i].sample.encoder_counts) << "tick " << i;
    ASSERT_EQ(hid[i].sample.position_m, ref[i].sample.position_m) << "tick " << i;
    ASSERT_EQ(hid[i].force_command_N, ref[i].force_law_N) << "tick " << i;
    EXPECT_EQ(hid[i].sample.sequence, static_cast<std::uint32_t>(i));
    EXPECT_EQ(hid[i].sample.device_time_us, static_cast<std::int64_t>(i) * 1000);
    if (i > 0 && hid[i].sample.encoder_counts != hid[i - 1].sample.encoder_counts) ++moved;
  }
  // The scene is not trivial: the spring swings the mass through many counts.
  EXPECT_GT(moved, 100);
  EXPECT_EQ(hid.front().sample.encoder_counts, 200);  // 5 mm / 25 µm

  dev.Deactivate();
  dev.Shutdown();
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const EmulatedHidRig::Stats after = rig.stats();
  EXPECT_EQ(after.output_units, 0);  // the disable command reached the firmware
}

// The cable is pulled mid-run: the host loop ends with force commanded zero
// and a clear message, and the board (self-powered, still running) zeroes its
// output by its watchdog once no command arrives.
TEST(HidEmulated, UnplugMidRunEndsWithZeroForceAndAMessage) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig rig({}, holder.Emulated());
  HidDeviceOptions options;
  options.read_timeout_ms = 20;
  options.watchdog_timeout_ms = 50;
  HidDevice dev("hid://1209:4852/EMU0001", options);
  SpringDamperLaw law(EmulatedRigTestLaw());
  LoopCore loop(dev, law);
  dev.Configure();
  dev.Activate();
  rig.Start();
  Clock::time_point next = Clock::now();
  TickRecord r;
  IoStatus s = IoStatus::kOk;
  int ok_ticks = 0;
  std::int16_t output_before = 0;
  for (int slot = 0; slot < 600; ++slot) {
    next += std::chrono::microseconds(1000);
    if (slot == 300) {
      output_before = rig.stats().output_units;
      rig.Unplug();
    }
    s = loop.Tick(&r);
    if (s == IoStatus::kOk) ++ok_ticks;
    if (s != IoStatus::kOk && s != IoStatus::kTimeout) break;
    SleepUntil(next);
  }
  std::printf("unplug: %d ok ticks, then %s: %s\n", ok_ticks, ToString(s),
              dev.last_error().c_str());
  std::printf("host:   %s\n", FormatCounters(dev.counters()).c_str());
  EXPECT_GE(ok_ticks, 290);
  EXPECT_EQ(s, IoStatus::kDisconnected);
  EXPECT_EQ(r.read_status, IoStatus::kDisconnected);
  EXPECT_EQ(r.force_command_N, 0.0);
  EXPECT_EQ(dev.last_error(),
            "hid://1209:4852/EMU0001 disconnected: read failed: hid_read_timeout: unexpected "
            "poll error (device disconnected)");
  EXPECT_NE(output_before, 0);  // the spring was pushing when the cable came out
  EXPECT_TRUE(EnumerateHidRigs().empty());  // gone from sysfs too
  // Further reads and writes report the disconnection, never crash.
  DeviceSample sample;
  EXPECT_EQ(dev.Read(&sample), IoStatus::kDisconnected);
  EXPECT_EQ(dev.Write(1.0), IoStatus::kDisconnected);
  // 50 ms without a command is within the watchdog; 51 ms is not.
  const std::int16_t held = rig.stats().output_units;  // the last command's force
  rig.AdvanceUnattended(50000);
  EXPECT_EQ(rig.stats().output_units, held);  // still held: not too early
  EXPECT_FALSE(rig.stats().watchdog_tripped);
  rig.AdvanceUnattended(51000);
  EXPECT_TRUE(rig.stats().watchdog_tripped);
  EXPECT_EQ(rig.stats().output_units, 0);
  // Every report the device made reached the host, except at most the one
  // answering the last command, in flight when the cable came out.
  const std::uint32_t sent = rig.stats().states_sent;
  EXPECT_LE(sent - dev.counters().reports_received, 1u);
  EXPECT_GE(sent, dev.counters().reports_received);
  EXPECT_EQ(dev.counters().lost, 0u);
  dev.Shutdown();
  EXPECT_EQ(dev.state(), LifecycleState::kFinalized);
}

// A free-running device (its own 1 kHz clock, like the firmware's timer):
// a host that stops commanding trips the device watchdog, and Read says so.
TEST(HidEmulated, LateHostTripsTheDeviceWatchdog) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig::Options rig_options;
  rig_options.clock = EmulatedHidRig::Clock::kFreeRunning;
  EmulatedHidRig rig(rig_options, holder.Emulated());
  // 20 ms: the reports still queued after the silence (the node keeps about
  // 64 of them, as hidraw's kernel queue does) are mostly past the trip.
  HidDeviceOptions options;
  options.watchdog_timeout_ms = 20;
  options.read_timeout_ms = 100;
  HidDevice dev("hid://1209:4852/EMU0001", options);
  dev.Configure();
  dev.Activate();
  rig.Start();
  DeviceSample sample;
  ASSERT_EQ(dev.Read(&sample), IoStatus::kOk) << dev.last_error();
  EXPECT_FALSE(sample.status_flags & HR_STATUS_WATCHDOG_TRIPPED);  // nothing commanded yet
  ASSERT_EQ(dev.Write(0.5), IoStatus::kOk);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));  // >> 20 ms without a command
  EXPECT_EQ(dev.Read(&sample), IoStatus::kFault);
  EXPECT_TRUE(sample.status_flags & HR_STATUS_WATCHDOG_TRIPPED);
  EXPECT_FALSE(sample.status_flags & HR_STATUS_FORCE_ENABLED);
  EXPECT_EQ(sample.echoed_sequence, 1u);  // the command did arrive
  EXPECT_NE(dev.last_error().find("device watchdog tripped"), std::string::npos)
      << dev.last_error();
  const EmulatedHidRig::Stats d = rig.stats();
  EXPECT_EQ(d.output_units, 0);
  EXPECT_EQ(d.commands.accepted, 1u);
  // Free-running: the host drained what queued up and counted it.
  const RigLinkCounters c = dev.counters();
  std::printf("free-running: %s\n", FormatCounters(c).c_str());
  EXPECT_GT(c.stale_drained, 0u);
  EXPECT_EQ(c.accepted, c.samples_used + c.stale_drained);
  EXPECT_LE(c.reports_received + c.lost, d.states_sent);
  dev.Shutdown();
}

// Ping-pong: each command is followed at once by a Read that waits for its
// echo, so the figure is the transport's own round trip (hidapi write ->
// emulated node -> firmware logic + plant step -> hidapi read).
TEST(HidEmulated, RoundTripLatencyIsMeasuredAndPrinted) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig rig({}, holder.Emulated());
  HidDeviceOptions options;
  options.read_timeout_ms = 100;
  HidDevice dev("hid://1209:4852/EMU0001", options);
  dev.Configure();
  dev.Activate();
  rig.Start();
  DeviceSample s;
  ASSERT_EQ(dev.Read(&s), IoStatus::kOk);
  constexpr int kRounds = 500;
  for (int i = 1; i <= kRounds; ++i) {
    ASSERT_EQ(dev.Write(0.0), IoStatus::kOk);
    ASSERT_EQ(dev.Read(&s), IoStatus::kOk) << dev.last_error();
    ASSERT_EQ(s.echoed_sequence, static_cast<std::uint32_t>(i));
  }
  const LatencyStats l = dev.latency();
  std::printf("hid ping-pong %s\n", FormatLatency(l).c_str());
  EXPECT_EQ(l.count, static_cast<std::uint64_t>(kRounds));
  EXPECT_GT(l.min_us, 0.0);
  EXPECT_LE(l.min_us, l.p50_us);
  EXPECT_LE(l.p50_us, l.p99_us);
  EXPECT_LE(l.p99_us, l.max_us);
  dev.Shutdown();
}

hr_state_report State(std::uint32_t seq) {
  hr_state_report s{};
  s.sequence = seq;
  s.timestamp_us = seq * 1000u;
  s.encoder_counts = 7;
  return s;
}

std::vector<std::uint8_t> Encoded(const hr_state_report& s) {
  std::vector<std::uint8_t> b(HR_REPORT_SIZE);
  EXPECT_EQ(hr_encode_state(&s, b.data()), HR_OK);
  return b;
}

// Reports that arrive through the real hidraw read path: malformed ones are
// rejected with their reason and counted, stale ones are not used, nothing
// crashes, and the session carries on.
TEST(HidEmulated, MalformedDuplicateAndOutOfOrderReportsAreRejectedAndCounted) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig rig({}, holder.Emulated());
  HidDeviceOptions options;
  options.read_timeout_ms = 100;
  HidDevice dev("hid://1209:4852/EMU0001", options);
  dev.Configure();
  dev.Activate();
  rig.Start();
  DeviceSample s;
  ASSERT_EQ(dev.Read(&s), IoStatus::kOk);  // STATE 0
  ASSERT_EQ(dev.Write(0.0), IoStatus::kOk);
  ASSERT_EQ(dev.Read(&s), IoStatus::kOk);  // STATE 1
  ASSERT_EQ(s.sequence, 1u);

  auto inject_and_read = [&](const std::vector<std::uint8_t>& bytes) {
    rig.InjectRaw(bytes);
    return dev.Read(&s);
  };
  const std::vector<std::uint8_t> full = Encoded(State(2));
  const std::vector<std::uint8_t> short_report(full.begin(), full.begin() + 10);
  EXPECT_EQ(inject_and_read(short_report), IoStatus::kProtocolError);
  EXPECT_NE(dev.last_error().find("only malformed reports arrived"), std::string::npos);

  auto bad_version = Encoded(State(2));
  bad_version[1] = 2;
  bad_version[62] = 0;  // recompute the CRC so only the version is wrong
  bad_version[63] = 0;
  {
    const std::uint16_t crc = hr_crc16(bad_version.data(), 62);
    bad_version[62] = crc & 0xFF;
    bad_version[63] = crc >> 8;
  }
  EXPECT_EQ(inject_and_read(bad_version), IoStatus::kProtocolError);

  auto corrupted = Encoded(State(2));
  corrupted[20] ^= 0x40;  // a flipped encoder bit
  EXPECT_EQ(inject_and_read(corrupted), IoStatus::kProtocolError);

  auto wrong_id = Encoded(State(2));
  wrong_id[0] = 0x07;
  EXPECT_EQ(inject_and_read(wrong_id), IoStatus::kProtocolError);

  EXPECT_EQ(inject_and_read(Encoded(State(1))), IoStatus::kTimeout);  // duplicate of STATE 1
  EXPECT_EQ(inject_and_read(Encoded(State(0))), IoStatus::kTimeout);  // out of order

  const RigLinkCounters c = dev.counters();
  std::printf("host:   %s\n", FormatCounters(c).c_str());
  EXPECT_EQ(c.rejected[HR_ERR_SHORT], 1u);
  EXPECT_EQ(c.rejected[HR_ERR_VERSION], 1u);
  EXPECT_EQ(c.rejected[HR_ERR_CHECKSUM], 1u);
  EXPECT_EQ(c.rejected[HR_ERR_REPORT_ID], 1u);
  EXPECT_EQ(c.rejected[HR_ERR_DUPLICATE], 1u);
  EXPECT_EQ(c.rejected[HR_ERR_OUT_OF_ORDER], 1u);
  EXPECT_EQ(c.rejected_total, 6u);
  EXPECT_EQ(c.accepted, 2u);
  EXPECT_EQ(c.reports_received, 8u);

  // The session goes on with the device's next real report.
  ASSERT_EQ(dev.Write(0.0), IoStatus::kOk);
  ASSERT_EQ(dev.Read(&s), IoStatus::kOk) << dev.last_error();
  EXPECT_EQ(s.sequence, 2u);
  EXPECT_EQ(s.echoed_sequence, 2u);
  dev.Shutdown();
}

TEST(HidEmulated, EmergencyStopIsAFaultAndZeroesTheForce) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig rig({}, holder.Emulated());
  HidDeviceOptions options;
  options.read_timeout_ms = 100;
  HidDevice dev("hid://1209:4852/EMU0001", options);
  dev.Configure();
  dev.Activate();
  rig.Start();
  DeviceSample s;
  ASSERT_EQ(dev.Read(&s), IoStatus::kOk);
  ASSERT_EQ(dev.Write(2.0), IoStatus::kOk);
  ASSERT_EQ(dev.Read(&s), IoStatus::kOk);
  EXPECT_EQ(rig.stats().output_units, 2000);
  rig.SetEmergencyStop(true);
  ASSERT_EQ(dev.Write(2.0), IoStatus::kOk);
  EXPECT_EQ(dev.Read(&s), IoStatus::kFault);
  EXPECT_TRUE(s.status_flags & HR_STATUS_EMERGENCY_STOP);
  EXPECT_NE(dev.last_error().find("emergency stop is active"), std::string::npos);
  EXPECT_EQ(rig.stats().output_units, 0);
  dev.Shutdown();
}

}  // namespace
}  // namespace hapticrig
