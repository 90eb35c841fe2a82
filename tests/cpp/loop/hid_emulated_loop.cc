// The real-time loop on the emulated hidraw rig (umockdev, see
// tests/cpp/transport/emulated_hid_rig.h): the real hidapi, the kernel file
// interface, the rig protocol and the reference firmware logic on a plant.
// Runs under umockdev-wrapper (CMakeLists.txt beside this file).
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "../transport/emulated_hid_rig.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/plant/plant.h"
#include "hapticrig/transport/hid_device.h"

namespace hapticrig {
namespace {

using testing::EmulatedHidRig;
using testing::EmulatedPlant;
using testing::EmulatedRigModel;
using testing::EmulatedRigTestLaw;
using testing::PlantBehindEncoder;

// The emulated rig's device (40000 counts/m, 8 N clamp) on a light damped plant.
struct PlantHolder : PlantBehindEncoder {
  explicit PlantHolder(const DeviceModel& model) : PlantBehindEncoder(model, 0.005) {}
};

std::vector<LogRecord> ReadRecords(const std::string& path) {
  const std::size_t header = ReadLogHeader(path)["header_bytes"].get<std::size_t>();
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(header));
  std::vector<LogRecord> out;
  LogRecord r;
  while (in.read(reinterpret_cast<char*>(&r), sizeof(r))) out.push_back(r);
  return out;
}

std::string TempPath(const char* name) {
  return ::testing::TempDir() + "/" + name + "_" + std::to_string(::getpid()) + ".hrlog";
}

// Acceptance: 10 s at 1 kHz, ticked by the rig's own 1 kHz report clock,
// every tick logged: records = ticks and samples + overruns = reports elapsed
// (10000, or more when the reports just before the 10000th were lost: the
// loop stops at the first report at or past it).
TEST(LoopOnEmulatedHid, TenSecondDeviceClockedRunLogsEveryTick) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig::Options ro;
  ro.clock = EmulatedHidRig::Clock::kFreeRunning;
  EmulatedHidRig rig(ro, holder.Emulated());
  HidDeviceOptions ho;
  ho.read_timeout_ms = 20;
  ho.watchdog_timeout_ms = 1000;  // this shared 2-core machine stalls for 100s of ms
  HidDevice dev("hid://1209:4852/EMU0001", ho);
  SpringDamperLaw law(EmulatedRigTestLaw());
  LoopOptions o;
  o.clock = ClockSource::kDevice;
  o.duration_s = 10.0;
  o.watchdog_s = 1.0;
  const std::string path = TempPath("hid10s");
  LogWriter log(path, {{"device", {{"uri", "hid://1209:4852/EMU0001"}}}});
  dev.Configure();
  dev.Activate();
  rig.Start();
  RealtimeLoop loop(dev, law, o, &log);
  const LoopSummary s = loop.Run();
  const LogWriterSummary w = log.Close(s.ToJson());
  dev.Shutdown();
  std::printf("%s", s.Report().c_str());
  EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
  EXPECT_EQ(s.samples + s.overruns, s.deadlines_elapsed);
  EXPECT_EQ(s.ticks, s.samples + s.read_timeouts + s.protocol_errors);
  EXPECT_GE(s.deadlines_elapsed, 10000u);
  EXPECT_EQ(w.records_written, s.ticks);
  EXPECT_EQ(w.ring_dropped, 0u);
  const auto recs = ReadRecords(path);
  ASSERT_EQ(recs.size(), s.ticks);
  // Every missed report is a gap in the tick index of the fresh-sample records.
  std::vector<std::uint64_t> fresh;
  for (const LogRecord& r : recs) {
    ASSERT_TRUE(RecordIntact(r));
    if (!(r.flags & (kFlagReadTimeout | kFlagReadError))) fresh.push_back(r.tick);
  }
  ASSERT_EQ(fresh.size(), s.samples);
  std::uint64_t gaps = fresh.front();
  for (std::size_t i = 1; i < fresh.size(); ++i) gaps += fresh[i] - fresh[i - 1] - 1;
  EXPECT_EQ(gaps, s.overruns);
  EXPECT_GE(fresh.back(), 9999u);
  EXPECT_LT(fresh[fresh.size() - 2], 9999u);
  EXPECT_GT(s.statistics.latency().count(), 0u);    // the rig echoes command sequences
  std::remove(path.c_str());
}

// Acceptance: the cable comes out mid-run: the loop stops on the
// disconnection with force zero commanded and the log complete up to it.
TEST(LoopOnEmulatedHid, UnplugEndsWithZeroForceAndACompleteLog) {
  PlantHolder holder(EmulatedRigModel());
  EmulatedHidRig::Options ro;
  ro.clock = EmulatedHidRig::Clock::kFreeRunning;
  EmulatedHidRig rig(ro, holder.Emulated());
  HidDeviceOptions ho;
  ho.read_timeout_ms = 20;
  ho.watchdog_timeout_ms = 200;
  HidDevice dev("hid://1209:4852/EMU0001", ho);
  SpringDamperLaw law(EmulatedRigTestLaw());
  LoopOptions o;
  o.clock = ClockSource::kDevice;
  o.duration_s = 5.0;
  o.watchdog_s = 0.5;
  const std::string path = TempPath("hidunplug");
  LogWriter log(path, nlohmann::json::object());
  dev.Configure();
  dev.Activate();
  rig.Start();
  RealtimeLoop loop(dev, law, o, &log);
  std::int64_t unplug_ns = 0;
  std::thread cable([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    unplug_ns = MonotonicNs();
    rig.Unplug();
  });
  const std::int64_t t0 = MonotonicNs();
  const LoopSummary s = loop.Run();
  cable.join();
  log.Close(s.ToJson());
  EXPECT_EQ(s.reason, StopReason::kDisconnected) << s.message;
  EXPECT_TRUE(s.force_zeroed);
  EXPECT_NE(s.last_force_command_N, 0.0);  // the spring was pushing before
  const auto recs = ReadRecords(path);
  ASSERT_EQ(recs.size(), s.ticks);
  for (const LogRecord& r : recs) ASSERT_TRUE(RecordIntact(r));
  EXPECT_TRUE(recs.back().flags & kFlagReadError);
  EXPECT_EQ(recs.back().force_command_N, 0.0);
  // The last good tick is close to the unplug (the loop start is ~t0).
  const double last_good_s = recs[recs.size() - 2].host_time_ns * 1e-9;
  EXPECT_NEAR(last_good_s, (unplug_ns - t0) * 1e-9, 0.1);
  EXPECT_EQ(ReadLogHeader(path)["summary"]["reason"], "disconnected");
  // The rig's own watchdog zeroes the actuator once commands stop.
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  EXPECT_EQ(rig.stats().output_units, 0);
  dev.Shutdown();
  std::remove(path.c_str());
}

}  // namespace
}  // namespace hapticrig
