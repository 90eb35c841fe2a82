// hidapi (hidraw backend) -> umockdev-emulated /dev/hidraw0 -> the compiled
// ATmega32u4 firmware on simavr (USB through the simulated controller) ->
// the plant at its pins. Runs under umockdev-wrapper.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>
#include <vector>

#include "avr_rig_firmware.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/loop/loop_core.h"
#include "hapticrig/transport/hardware_transports.h"
#include "hapticrig/transport/hid_device.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

using testing::AvrRig;
using testing::AvrRigFirmware;
using testing::EmulatedHidRig;
using testing::EmulatedPlant;
using testing::EmulatedRigModel;
using testing::EmulatedRigTestLaw;

constexpr double kX0 = 0.005;  // initial displacement [m]

EmulatedHidRig::Options AvrOptions(std::shared_ptr<AvrRigFirmware>* fw, double x0_m = kX0) {
  AvrRig::Options o;
  o.elf_path = HAPTICRIG_AVR_ELF;
  o.x0_m = x0_m;
  *fw = std::make_shared<AvrRigFirmware>(EmulatedRigModel(), o);
  EmulatedHidRig::Options ro;
  ro.firmware = *fw;
  ro.manufacturer = (*fw)->manufacturer();
  ro.product = (*fw)->product();
  return ro;
}

TEST(AvrHidEmulated, TheBoardIsListedAsHapticrigDevicesShowsIt) {
  std::shared_ptr<AvrRigFirmware> fw;
  EmulatedHidRig rig(AvrOptions(&fw), EmulatedPlant{});
  std::vector<std::string> problems;
  const auto rigs = ListAttachedRigs(&problems);
  ASSERT_EQ(rigs.size(), 1u);
  EXPECT_EQ(rigs[0].error, "");
  EXPECT_EQ(rigs[0].info.uri, "hid://1209:4852/AVR32U4-0001");
  EXPECT_EQ(rigs[0].info.name, "hapticrig haptic rig (ATmega32u4)");
  EXPECT_EQ(rigs[0].info.firmware_version, "1.0.0");
  EXPECT_DOUBLE_EQ(rigs[0].info.counts_per_m, 40000.0);
  EXPECT_NEAR(rigs[0].info.max_force_N, 8.0, 1e-6);
}

// 2 s of the spring-damper (K = 200 N/m, B = 1 Ns/m, 100 Hz filter) from
// x0 = 5 mm through hidapi, paced at 1 kHz, against the same scene on the sim
// transport. What the firmware adds: force quantized to the PWM step
// (8 N / 799 = 10 mN instead of the 1 mN command unit), the plant sampled at
// 125 us substeps with the force at the pins (the command takes effect
// ~0.4 ms after it arrives instead of at the period boundary), and encoder
// edges spread over each substep. The swing agrees within a few counts; the
// figures printed are the cost of the firmware on the simulated MCU.
TEST(AvrHidEmulated, TwoSecondSpringSessionThroughTheCompiledFirmwareTracksTheSimTransport) {
  const DeviceModel model = EmulatedRigModel();
  constexpr int kTicks = 2000;
  SimDeviceOptions sim_options;
  sim_options.x0_m = kX0;
  SimDevice sim(model, sim_options);
  SpringDamperLaw sim_law(EmulatedRigTestLaw());
  LoopCore sim_loop(sim, sim_law);
  sim.Configure();
  sim.Activate();
  std::vector<TickRecord> ref(kTicks);
  for (int i = 0; i < kTicks; ++i) ASSERT_EQ(sim_loop.Tick(&ref[i]), IoStatus::kOk);

  std::shared_ptr<AvrRigFirmware> fw;
  EmulatedHidRig rig(AvrOptions(&fw), EmulatedPlant{});
  HidDeviceOptions options;
  options.read_timeout_ms = 50;
  HidDevice dev("hid://1209:4852/AVR32U4-0001", options);
  SpringDamperLaw law(EmulatedRigTestLaw());
  LoopCore loop(dev, law);
  dev.Configure();
  dev.Activate();
  fw->rig().ResetMetrics();
  const AvrRig::Metrics before = fw->rig().metrics();
  rig.Start();
  std::vector<TickRecord> hid;
  int timeouts = 0;
  auto next = std::chrono::steady_clock::now();
  const auto start = next;
  for (int slot = 0; slot < kTicks + 500 && static_cast<int>(hid.size()) < kTicks; ++slot) {
    next += std::chrono::microseconds(1000);
    TickRecord r;
    const IoStatus s = loop.Tick(&r);
    if (s == IoStatus::kTimeout) {
      ++timeouts;
    } else {
      ASSERT_EQ(s, IoStatus::kOk) << ToString(s) << ": " << dev.last_error();
      hid.push_back(r);
    }
    std::this_thread::sleep_until(next);
  }
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_EQ(static_cast<int>(hid.size()), kTicks);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const RigLinkCounters c = dev.counters();
  const EmulatedHidRig::Stats d = rig.stats();
  AvrRig::Metrics m = fw->rig().metrics();
  std::printf("avr hid session: %d ticks in %.3f s wall, %d read timeouts\n", kTicks, elapsed_s,
              timeouts);
  std::printf("host:   %s\n", FormatCounters(c).c_str());
  std::printf("device: %u STATE sent, firmware %u COMMAND received, %u accepted, %u rejected\n",
              d.states_sent, d.commands.received, d.commands.accepted, d.commands.rejected_total);
  std::printf("command to echo seen by the next 1 kHz tick: %s\n",
              FormatLatency(dev.latency()).c_str());
  const double ticks = static_cast<double>(m.ticks - before.ticks);
  const double tick_avg = (m.tick_cycles_sum - before.tick_cycles_sum) / ticks;
  const double busy = static_cast<double>(m.busy_cycles - before.busy_cycles) /
                      static_cast<double>(m.run_cycles - before.run_cycles);
  std::printf("simulated ATmega32u4 @16 MHz: tick (watchdog + clamp + PWM + STATE encode + IN "
              "write) %.0f cycles avg, %llu max = %.1f %% of the 16000-cycle tick; CPU busy %.1f "
              "%% (tick + COMMAND decode + USB + encoder ISRs); %llu encoder edges\n",
              tick_avg, static_cast<unsigned long long>(m.tick_cycles_max), 100.0 * tick_avg / 16000,
              100.0 * busy, static_cast<unsigned long long>(m.edges_sent - before.edges_sent));

  std::printf("RAM: deepest stack leaves %lld bytes above static data (of 2560 B SRAM)\n",
              static_cast<long long>(fw->rig().stack_margin_bytes()));
  EXPECT_GT(fw->rig().stack_margin_bytes(), 512);
  EXPECT_EQ(d.commands.received, c.commands_sent);
  EXPECT_EQ(d.commands.accepted, c.commands_sent);
  EXPECT_EQ(d.commands.rejected_total, 0u);
  EXPECT_EQ(c.rejected_total, 0u);
  EXPECT_EQ(c.lost, 0u);
  EXPECT_EQ(c.accepted, c.samples_used + c.stale_drained);
  // Each STATE echoes the command before it: the firmware applied every
  // command within the period it arrived in.
  for (int i = 1; i < kTicks; ++i) {
    ASSERT_EQ(hid[i].sample.sequence, hid[i - 1].sample.sequence + 1) << i;
    ASSERT_EQ(hid[i].sample.device_time_us - hid[i - 1].sample.device_time_us, 1000) << i;
  }
  EXPECT_EQ(hid.front().sample.encoder_counts, 200);  // 5 mm / 25 us: absolute counts
  double max_err = 0.0, sum_sq = 0.0;
  int moved = 0;
  for (int i = 0; i < kTicks; ++i) {
    const double e = hid[i].sample.position_m - ref[i].sample.position_m;
    max_err = std::max(max_err, std::fabs(e));
    sum_sq += e * e;
    if (i > 0 && hid[i].sample.encoder_counts != hid[i - 1].sample.encoder_counts) ++moved;
  }
  std::printf("position vs sim transport: max |error| %.1f um (%.1f counts), rms %.1f um\n",
              max_err * 1e6, max_err / model.delta_m, std::sqrt(sum_sq / kTicks) * 1e6);
  EXPECT_GT(moved, 100);
  EXPECT_LT(max_err, 0.2 * kX0);  // the same swing, not a different motion
  EXPECT_LT(tick_avg, 0.5 * 16000);
  dev.Deactivate();
  dev.Shutdown();
}

}  // namespace
}  // namespace hapticrig
