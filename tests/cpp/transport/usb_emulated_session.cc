// End-to-end: UsbDevice -> libusb (async interrupt transfers) -> emulated
// usbfs node (umockdev URB handler) -> reference firmware logic -> plant.
// Runs under umockdev-wrapper (see CMakeLists.txt beside this file).
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>
#include <vector>

#include "emulated_usb_rig.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/loop/loop_core.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/plant/plant.h"
#include "hapticrig/transport/rig_link.h"
#include "hapticrig/transport/sim_device.h"
#include "hapticrig/transport/usb_device.h"

namespace hapticrig {
namespace {

using testing::EmulatedPlant;
using testing::EmulatedRigModel;
using testing::EmulatedRigTestLaw;
using testing::PlantBehindEncoder;
using testing::EmulatedUsbRig;
using Clock = std::chrono::steady_clock;

constexpr double kX0 = 0.005;

hr_description_report Description() {
  hr_description_report d{};
  d.report_period_us = 1000;
  d.counts_per_m = 40000.0f;
  d.newtons_per_unit = 0.001f;
  d.max_force_units = 8000;
  std::strcpy(d.serial, "USB0001");
  d.firmware_major = 1;
  return d;
}

struct PlantHolder : PlantBehindEncoder {
  explicit PlantHolder(const DeviceModel& model) : PlantBehindEncoder(model, kX0) {}
};

class CommandQuantizer final : public ForceFilter {
 public:
  explicit CommandQuantizer(const hr_description_report& d) : d_(d) {}
  double Filter(const DeviceSample&, double law_force_N, std::uint32_t*) noexcept override {
    return UnitsToForce(ForceToUnits(law_force_N, d_), d_);
  }

 private:
  hr_description_report d_;
};

TEST(UsbEmulated, EnumerationReadsTheSerialString) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedUsbRig rig(Description(), holder.Emulated());
  const auto rigs = EnumerateUsbRigs();
  ASSERT_EQ(rigs.size(), 1u);
  EXPECT_EQ(rigs[0].error, "");
  EXPECT_EQ(rigs[0].bus, 1);
  EXPECT_EQ(rigs[0].address, 3);
  EXPECT_EQ(rigs[0].serial, "USB0001");
  EXPECT_EQ(rigs[0].uri, "usb://1209:4853/USB0001");
}

TEST(UsbEmulated, ConfigureReadsTheDescriptionByControlRequest) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedUsbRig rig(Description(), holder.Emulated());
  UsbDevice dev("usb://1209:4853/USB0001");
  dev.Configure();
  const DeviceInfo info = dev.Info();
  EXPECT_EQ(info.uri, "usb://1209:4853/USB0001");
  EXPECT_EQ(info.serial, "USB0001");
  EXPECT_DOUBLE_EQ(info.counts_per_m, 40000.0);
  EXPECT_NEAR(info.max_force_N, 8.0, 1e-6);
  dev.Shutdown();
  EXPECT_GT(rig.stats().control_requests, 0u);
}

// 1 s at 1 kHz through libusb's asynchronous interrupt transfers; the same
// scene on the sim transport in lockstep gives the same trajectory.
TEST(UsbEmulated, OneSecondSessionMatchesTheSimTransportSampleForSample) {
  const DeviceModel model = EmulatedRigModel();
  constexpr int kTicks = 1000;
  SimDeviceOptions sim_options;
  sim_options.x0_m = kX0;
  SimDevice sim(model, sim_options);
  SpringDamperLaw sim_law(EmulatedRigTestLaw());
  CommandQuantizer quantizer(Description());
  LoopCore sim_loop(sim, sim_law, &quantizer);
  sim.Configure();
  sim.Activate();
  std::vector<TickRecord> ref(kTicks);
  for (int i = 0; i < kTicks; ++i) ASSERT_EQ(sim_loop.Tick(&ref[i]), IoStatus::kOk);

  PlantHolder holder(model);
  EmulatedUsbRig rig(Description(), holder.Emulated());
  UsbDeviceOptions options;
  options.read_timeout_ms = 20;
  UsbDevice dev("usb://1209:4853/USB0001", options);
  SpringDamperLaw law(EmulatedRigTestLaw());
  LoopCore loop(dev, law);
  dev.Configure();
  dev.Activate();
  rig.Start();
  std::vector<TickRecord> usb;
  usb.reserve(kTicks);
  int timeouts = 0;
  Clock::time_point next = Clock::now();
  const Clock::time_point start = next;
  for (int slot = 0; slot < kTicks + 200 && static_cast<int>(usb.size()) < kTicks; ++slot) {
    next += std::chrono::microseconds(1000);
    TickRecord r;
    const IoStatus s = loop.Tick(&r);
    if (s == IoStatus::kTimeout) {
      ++timeouts;
    } else {
      ASSERT_EQ(s, IoStatus::kOk) << ToString(s) << ": " << dev.last_error();
      usb.push_back(r);
    }
    std::this_thread::sleep_until(next);
  }
  const double elapsed_s = std::chrono::duration<double>(Clock::now() - start).count();
  ASSERT_EQ(static_cast<int>(usb.size()), kTicks);
  DeviceSample last;
  ASSERT_EQ(dev.Read(&last), IoStatus::kOk) << dev.last_error();
  const RigLinkCounters c = dev.counters();
  const EmulatedUsbRig::Stats d = rig.stats();
  std::printf("emulated usb session: %d ticks in %.3f s, %d read timeouts\n", kTicks, elapsed_s,
              timeouts);
  std::printf("host:   %s\n", FormatCounters(c).c_str());
  std::printf("device: %u STATE sent, %u COMMAND received, %u accepted, %u URBs submitted, %u "
              "reaped\n",
              d.states_sent, d.commands.received, d.commands.accepted, d.urbs_submitted,
              d.urbs_reaped);
  std::printf("command to echo seen by the next 1 kHz tick: %s\n",
              FormatLatency(dev.latency()).c_str());
  EXPECT_EQ(c.commands_sent, static_cast<std::uint64_t>(kTicks));
  EXPECT_EQ(c.commands_failed, 0u);
  EXPECT_EQ(d.commands.accepted, c.commands_sent);
  EXPECT_EQ(d.commands.rejected_total, 0u);
  EXPECT_EQ(d.states_sent, static_cast<std::uint32_t>(kTicks + 1));
  EXPECT_EQ(c.reports_received, d.states_sent);
  EXPECT_EQ(c.rejected_total, 0u);
  EXPECT_EQ(c.lost, 0u);
  EXPECT_EQ(c.accepted, c.samples_used + c.stale_drained);
  EXPECT_EQ(dev.frames_dropped_overflow(), 0u);
  for (int i = 0; i < kTicks; ++i) {
    ASSERT_EQ(usb[i].sample.encoder_counts, ref[i].sample.encoder_counts) << "tick " << i;
    ASSERT_EQ(usb[i].force_command_N, ref[i].force_law_N) << "tick " << i;
  }
  dev.Deactivate();
  dev.Shutdown();
  EXPECT_EQ(rig.stats().output_units, 0);
}

// Ping-pong round trip through libusb's asynchronous transfers.
TEST(UsbEmulated, RoundTripLatencyIsMeasuredAndPrinted) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedUsbRig rig(Description(), holder.Emulated());
  UsbDeviceOptions options;
  options.read_timeout_ms = 100;
  UsbDevice dev("usb://1209:4853/USB0001", options);
  dev.Configure();
  dev.Activate();
  rig.Start();
  DeviceSample s;
  ASSERT_EQ(dev.Read(&s), IoStatus::kOk) << dev.last_error();
  constexpr int kRounds = 300;
  for (int i = 1; i <= kRounds; ++i) {
    ASSERT_EQ(dev.Write(0.0), IoStatus::kOk) << dev.last_error();
    ASSERT_EQ(dev.Read(&s), IoStatus::kOk) << dev.last_error();
    ASSERT_EQ(s.echoed_sequence, static_cast<std::uint32_t>(i));
  }
  const LatencyStats l = dev.latency();
  std::printf("usb ping-pong %s\n", FormatLatency(l).c_str());
  EXPECT_EQ(l.count, static_cast<std::uint64_t>(kRounds));
  EXPECT_LE(l.min_us, l.p50_us);
  EXPECT_LE(l.p99_us, l.max_us);
  dev.Shutdown();
}

TEST(UsbEmulated, UnplugEndsTheLoopWithZeroForceAndAMessage) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedUsbRig rig(Description(), holder.Emulated());
  UsbDeviceOptions options;
  options.read_timeout_ms = 20;
  UsbDevice dev("usb://1209:4853/USB0001", options);
  SpringDamperLaw law(EmulatedRigTestLaw());
  LoopCore loop(dev, law);
  dev.Configure();
  dev.Activate();
  rig.Start();
  TickRecord r;
  IoStatus s = IoStatus::kOk;
  int ok_ticks = 0;
  for (int slot = 0; slot < 400; ++slot) {
    if (slot == 200) rig.Unplug();
    s = loop.Tick(&r);
    if (s == IoStatus::kOk) ++ok_ticks;
    if (s != IoStatus::kOk && s != IoStatus::kTimeout) break;
  }
  std::printf("usb unplug: %d ok ticks, then %s: %s\n", ok_ticks, ToString(s),
              dev.last_error().c_str());
  EXPECT_GE(ok_ticks, 199);
  EXPECT_EQ(s, IoStatus::kDisconnected);
  EXPECT_EQ(r.force_command_N, 0.0);
  EXPECT_NE(dev.last_error().find("usb://1209:4853/USB0001 disconnected"), std::string::npos)
      << dev.last_error();
  DeviceSample sample;
  EXPECT_EQ(dev.Read(&sample), IoStatus::kDisconnected);
  EXPECT_EQ(dev.Write(1.0), IoStatus::kDisconnected);
  dev.Shutdown();
  EXPECT_EQ(dev.state(), LifecycleState::kFinalized);
}

}  // namespace
}  // namespace hapticrig
