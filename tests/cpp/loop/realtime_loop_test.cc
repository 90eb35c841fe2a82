// The paced loop: every deadline is either a tick or a counted overrun, each
// clock paces as specified, every way out ends with zero force, and the
// statistics describe the run.
#include "hapticrig/loop/realtime_loop.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/transport/sim_device.h"
#include "scripted_device.h"

namespace hapticrig {
namespace {

using testing::ScriptedDevice;
using testing::ScriptedDeviceOptions;
using testing::TestSpringDamper;

DeviceModel Phantom() {
  return DeviceModel::Load(std::string(HAPTICRIG_SOURCE_DIR) + "/calibration/phantom/model.json");
}

std::string TempPath(const char* name) {
  return ::testing::TempDir() + "/" + name + "_" + std::to_string(::getpid()) + ".hrlog";
}

std::vector<LogRecord> ReadRecords(const std::string& path) {
  const std::size_t header = ReadLogHeader(path)["header_bytes"].get<std::size_t>();
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(header));
  std::vector<LogRecord> out;
  LogRecord r;
  while (in.read(reinterpret_cast<char*>(&r), sizeof(r))) out.push_back(r);
  return out;
}

TEST(RealtimeLoop, HostClockAccountsForEveryDeadlineAndLogsEveryTick) {
  // 0.5 s at 1 kHz on the simulated Phantom rendering a spring-damper pushed
  // off centre: ticks + overruns = 500, one record per tick, and each tick k
  // starts at or after its absolute deadline (k + 1) T, never before.
  SimDeviceOptions so;
  so.x0_m = 0.002;
  SimDevice dev(Phantom(), so);
  SpringDamperParameters p;
  p.K_N_per_m = 100.0;
  p.B_Ns_per_m = 0.5;
  p.f0_Hz = 100.0;
  p.n = 2;
  SpringDamperLaw law(p);
  LoopOptions o;
  o.rate_hz = 1000.0;
  o.duration_s = 0.5;
  o.clock = ClockSource::kHost;
  const std::string path = TempPath("host");
  LogWriter log(path, {{"test", "host"}});
  RealtimeLoop loop(dev, law, o, &log);
  const LoopSummary s = loop.Run();
  log.Close(s.ToJson());

  EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
  EXPECT_TRUE(s.usable);
  EXPECT_TRUE(s.force_zeroed);
  EXPECT_EQ(s.deadlines_planned, 500u);
  EXPECT_EQ(s.ticks + s.overruns, 500u);
  EXPECT_GE(s.elapsed_s, 0.5);
  EXPECT_EQ(s.statistics.period().count() + 1, s.ticks);
  // The sim echoes each command in the next sample: one latency per tick.
  EXPECT_EQ(s.statistics.latency().count() + 1, s.ticks);

  const auto recs = ReadRecords(path);
  ASSERT_EQ(recs.size(), s.ticks);
  std::uint64_t gaps = 0;
  for (std::size_t i = 0; i < recs.size(); ++i) {
    ASSERT_TRUE(RecordIntact(recs[i]));
    ASSERT_GE(recs[i].host_time_ns, static_cast<std::int64_t>(recs[i].tick + 1) * 1000000);
    if (i > 0) gaps += recs[i].tick - recs[i - 1].tick - 1;
  }
  // Missing tick indices (inside the run and after the last record) are the overruns.
  EXPECT_EQ(recs.front().tick, 0u);
  EXPECT_EQ(gaps + (499 - recs.back().tick), s.overruns);
  // The spring pulls the mass back: the logged force opposes the offset.
  EXPECT_LT(recs.front().force_command_N, 0.0);
  for (const LogRecord& r : recs) ASSERT_EQ(r.force_command_N, r.force_law_N);  // no limit hit
  EXPECT_EQ(ReadLogHeader(path)["summary"]["ticks"], s.ticks);
  std::remove(path.c_str());
}

TEST(RealtimeLoop, LockstepRunsExactlyNTicksUnpaced) {
  SimDevice dev(Phantom());
  TestSpringDamper law(50.0, 0.0, 0.001);
  LoopOptions o;
  o.clock = ClockSource::kLockstep;
  o.rate_hz = 1000.0;
  o.duration_s = 20.0;  // 20000 ticks, far faster than real time
  RealtimeLoop loop(dev, law, o);
  const LoopSummary s = loop.Run();
  EXPECT_EQ(s.reason, StopReason::kCompleted);
  EXPECT_EQ(s.ticks, 20000u);
  EXPECT_EQ(s.overruns, 0u);
  EXPECT_LT(s.elapsed_s, 5.0);
  EXPECT_EQ(s.statistics.period().count(), 0u);  // no pacing, no period statistics
  EXPECT_EQ(s.statistics.compute().count(), 20000u);
}

TEST(RealtimeLoop, RecordColumnsHoldTheRecordsValuesTickForTick) {
  // The columns a trial keeps are the records' tick, x_hat, force and flags,
  // entry for entry, on ticks with and without a fresh sample (rejected
  // reports: read-error flag, zero force), with or without virtual time.
  for (const bool virtual_time : {false, true}) {
    ScriptedDeviceOptions d;
    d.x0_m = 0.01;
    d.bad_reports_at_read = 50;
    d.bad_reports = 2;
    ScriptedDevice dev(d);
    TestSpringDamper law(100.0, 0.0, 0.001);
    LoopOptions o;
    o.clock = ClockSource::kLockstep;
    o.duration_s = 0.2;
    o.lockstep_timing = !virtual_time;
    std::vector<LogRecord> records;
    records.reserve(256);
    RecordColumns columns(256);
    RealtimeLoop loop(dev, law, o);
    loop.set_record_buffer(&records);
    loop.set_record_columns(&columns);
    const LoopSummary s = loop.Run();
    ASSERT_EQ(s.reason, StopReason::kCompleted) << s.message;
    ASSERT_EQ(records.size(), 200u);
    ASSERT_EQ(columns.size(), records.size());
    for (std::size_t i = 0; i < records.size(); ++i) {
      EXPECT_EQ(columns.tick()[i], records[i].tick) << i;
      EXPECT_EQ(columns.x_hat_m()[i], records[i].x_hat_m) << i;
      EXPECT_EQ(columns.force_command_N()[i], records[i].force_command_N) << i;
      EXPECT_EQ(columns.flags()[i], records[i].flags) << i;
    }
    EXPECT_TRUE(columns.flags()[50] & kFlagReadError);  // a rejected report
    EXPECT_EQ(columns.force_command_N()[50], 0.0);
  }
}

TEST(RealtimeLoop, RecordColumnsKeepTheFirstTicksThatFitAndNeverGrow) {
  SimDevice dev(Phantom());
  TestSpringDamper law(50.0, 0.0, 0.001);
  LoopOptions o;
  o.clock = ClockSource::kLockstep;
  o.duration_s = 0.1;  // 100 ticks into room for 40
  o.lockstep_timing = false;
  RecordColumns columns(40);
  RealtimeLoop loop(dev, law, o);
  loop.set_record_columns(&columns);
  const LoopSummary s = loop.Run();
  EXPECT_EQ(s.ticks, 100u);
  EXPECT_EQ(columns.size(), 40u);
  EXPECT_EQ(columns.capacity(), 40u);
  for (std::size_t i = 0; i < columns.size(); ++i) EXPECT_EQ(columns.tick()[i], i);
}

TEST(RealtimeLoop, DeviceClockTicksOnReportsAndCountsSkippedOnesAsOverruns) {
  // A device reporting every 1 ms that loses every 60th report: 400 reports
  // planned, 6 lost on the bus, so 394 ticks + 6 overruns.
  ScriptedDeviceOptions d;
  d.paced = true;
  d.skip_every = 60;
  ScriptedDevice dev(d);
  TestSpringDamper law(10.0, 0.0, 0.001);
  LoopOptions o;
  o.clock = ClockSource::kDevice;
  o.duration_s = 0.4;
  const std::string path = TempPath("device");
  LogWriter log(path, nlohmann::json::object());
  RealtimeLoop loop(dev, law, o, &log);
  const LoopSummary s = loop.Run();
  log.Close(s.ToJson());
  EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
  EXPECT_EQ(s.samples + s.overruns, 400u);
  EXPECT_EQ(s.ticks, s.samples);  // no timeouts
  EXPECT_EQ(s.deadlines_elapsed, 400u);
  EXPECT_EQ(s.overruns, 6u);
  EXPECT_GE(s.elapsed_s, 0.4);
  const auto recs = ReadRecords(path);
  ASSERT_EQ(recs.size(), s.ticks);
  int gap_flags = 0;
  for (const LogRecord& r : recs) gap_flags += (r.flags & kFlagSequenceGap) ? 1 : 0;
  EXPECT_EQ(gap_flags, 6);
  std::remove(path.c_str());
}

TEST(RealtimeLoop, DisconnectionStopsWithZeroForceAndACompleteLogUpToIt) {
  ScriptedDeviceOptions d;
  d.x0_m = 0.01;
  d.disconnect_after_reads = 150;
  ScriptedDevice dev(d);
  TestSpringDamper law(100.0, 0.0, 0.001);
  LoopOptions o;
  o.duration_s = 1.0;
  const std::string path = TempPath("unplug");
  LogWriter log(path, nlohmann::json::object());
  RealtimeLoop loop(dev, law, o, &log);
  const LoopSummary s = loop.Run();
  log.Close(s.ToJson());
  EXPECT_EQ(s.reason, StopReason::kDisconnected);
  EXPECT_FALSE(s.usable);
  EXPECT_TRUE(s.force_zeroed);
  const auto recs = ReadRecords(path);
  EXPECT_EQ(s.message, "device disconnected on read at tick " + std::to_string(recs.back().tick));
  ASSERT_EQ(recs.size(), 151u);  // 150 good ticks and the failing one
  EXPECT_TRUE(recs.back().flags & kFlagReadError);
  EXPECT_EQ(recs.back().force_command_N, 0.0);
  for (std::size_t i = 0; i + 1 < recs.size(); ++i) EXPECT_EQ(recs[i].sequence, i + 1);
  EXPECT_EQ(ReadLogHeader(path)["summary"]["reason"], "disconnected");
}

TEST(RealtimeLoop, IsolatedRejectedReportsZeroTheForceOnceAndARunOfThemStops) {
  // Up to 3 malformed reports in a row: that tick commands zero force and the
  // run goes on; a 4th in a row ends it as a device error.
  for (const int bad : {3, 4}) {
    ScriptedDeviceOptions d;
    d.x0_m = 0.01;
    d.bad_reports_at_read = 50;
    d.bad_reports = bad;
    ScriptedDevice dev(d);
    TestSpringDamper law(100.0, 0.0, 0.001);
    LoopOptions o;
    o.clock = ClockSource::kLockstep;
    o.duration_s = 0.2;
    RealtimeLoop loop(dev, law, o);
    const LoopSummary s = loop.Run();
    EXPECT_EQ(s.protocol_errors, static_cast<std::uint64_t>(bad));
    if (bad == 3) {
      EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
      EXPECT_LT(dev.writes.at(49), 0.0);  // the spring pushing back before the bad reports
      EXPECT_EQ(dev.writes.at(50), 0.0);            // SafeStop for each rejected report
      EXPECT_EQ(dev.writes.at(52), 0.0);
      EXPECT_NE(dev.writes.at(53), 0.0);            // rendering resumes
    } else {
      EXPECT_EQ(s.reason, StopReason::kDeviceError);
      EXPECT_EQ(s.message, "device protocol error on read at tick 53");
    }
  }
}

TEST(RealtimeLoop, WatchdogStopsWhenReportsStopComing) {
  ScriptedDeviceOptions d;
  d.paced = true;
  d.timeouts_after_reads = 20;
  ScriptedDevice dev(d);
  TestSpringDamper law(10.0, 0.0, 0.001);
  LoopOptions o;
  o.clock = ClockSource::kDevice;
  o.watchdog_s = 0.05;
  RealtimeLoop loop(dev, law, o);
  const LoopSummary s = loop.Run();
  EXPECT_EQ(s.reason, StopReason::kWatchdog);
  EXPECT_EQ(s.message.rfind("watchdog: no fresh device sample for ", 0), 0u) << s.message;
  EXPECT_GE(s.read_timeouts, 1u);
  EXPECT_EQ(s.ticks, 20u + s.read_timeouts);  // 20 fresh samples, then only timeouts
  EXPECT_EQ(dev.force(), 0.0);
}

TEST(RealtimeLoop, SigintEndsTheRunCleanlyWithZeroForce) {
  ScriptedDeviceOptions d;
  d.x0_m = 0.01;
  ScriptedDevice dev(d);
  TestSpringDamper law(100.0, 0.0, 0.001);
  LoopOptions o;
  o.duration_s = 10.0;
  RealtimeLoop loop(dev, law, o);
  std::thread killer([] {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    ::kill(::getpid(), SIGINT);
  });
  const LoopSummary s = loop.Run();
  killer.join();
  EXPECT_EQ(s.reason, StopReason::kInterrupted);
  EXPECT_EQ(s.message, "interrupted by signal 2");
  EXPECT_LT(s.elapsed_s, 1.0);
  EXPECT_NE(dev.writes.at(dev.writes.size() - 2), 0.0);  // the spring was pushing
  EXPECT_EQ(dev.writes.back(), 0.0);                     // and the last command is zero
}

TEST(RealtimeLoop, RequestStopFromAnotherThread) {
  ScriptedDevice dev(ScriptedDeviceOptions{});
  TestSpringDamper law(10.0, 0.0, 0.001);
  LoopOptions o;
  o.duration_s = 10.0;
  RealtimeLoop loop(dev, law, o);
  std::thread stopper([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    loop.RequestStop();
  });
  const LoopSummary s = loop.Run();
  stopper.join();
  EXPECT_EQ(s.reason, StopReason::kStopRequested);
  EXPECT_TRUE(s.usable);
  EXPECT_EQ(s.ticks + s.overruns, s.deadlines_elapsed);
}

TEST(RealtimeLoop, RefusedRealtimeRequestsWarnAndCarryOn) {
  ScriptedDevice dev(ScriptedDeviceOptions{});
  TestSpringDamper law(10.0, 0.0, 0.001);
  LoopOptions o;
  o.duration_s = 0.05;
  o.realtime.cpu = 4095;  // no such CPU: pinning must be refused
  o.realtime.print_warnings = false;
  RealtimeLoop loop(dev, law, o);
  const LoopSummary s = loop.Run();
  EXPECT_EQ(s.reason, StopReason::kCompleted);
  ASSERT_EQ(s.warnings.size(), 1u);
  EXPECT_EQ(s.warnings[0].rfind("cannot pin the loop to CPU 4095 (", 0), 0u) << s.warnings[0];
  EXPECT_NE(s.warnings[0].find("continuing unpinned"), std::string::npos);
}

TEST(RealtimeLoop, BadOptionsNameTheValue) {
  ScriptedDevice dev(ScriptedDeviceOptions{});
  TestSpringDamper law(10.0, 0.0, 0.001);
  LoopOptions o;
  o.rate_hz = 20000.0;
  try {
    RealtimeLoop loop(dev, law, o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(),
                 "loop rate must be in [250, 10000] Hz for a paced loop, got 20000 Hz (use the "
                 "lockstep clock for other rates)");
  }
  EXPECT_THROW(ParseClockSource("wall"), std::invalid_argument);
}

}  // namespace
}  // namespace hapticrig
