// Fault injection on the device path: the real-time loop with a spring-damper
// law (F = -K x̂ - B v̂, K = 200 N/m, so the handle, started 2 mm off centre, is
// pushed with about 0.4 N before the fault) on the simulated Phantom (sim
// transport), with one fault injected per test by FaultDevice. For each fault
// the test checks the three promises of the safety design:
//  1. safe state within one tick of detection: no tick runs after the tick
//     that detects the fault, and the device's last command is 0 N, sent in
//     that same tick (for impossible samples the tick's own command is 0 N);
//  2. the run says what happened (StopReason and a message naming the fault);
//  3. the log holds every tick up to and including the fault tick, each
//     record intact (checksum) and in order.
// The same faults injected on the device side of the emulated hidraw rig (real
// hidapi, kernel file interface and rig protocol) are
// tests/cpp/loop/hid_emulated_faults.cc (HidDeviceFaults.*); the disconnect
// there is tests/cpp/loop/hid_emulated_loop.cc (LoopOnEmulatedHid.Unplug...),
// the firmware watchdog tests/cpp/firmware/firmware_logic_test.cc.
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "../loop/scripted_device.h"
#include "fault_device.h"
#include "hapticrig/logging/log_writer.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

using testing::Fault;
using testing::FaultDevice;
using testing::FaultOptions;

constexpr double kStiffness_N_per_m = 200.0;
constexpr double kDamping_Ns_per_m = 0.5;

std::unique_ptr<SimDevice> Phantom() {
  const DeviceModel m =
      DeviceModel::Load(std::string(HAPTICRIG_SOURCE_DIR) + "/calibration/phantom/model.json");
  SimDeviceOptions so;
  so.x0_m = 0.002;
  return std::make_unique<SimDevice>(m, so);
}

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "/fault_" + name + "_" + std::to_string(::getpid()) + ".hrlog";
}

std::vector<LogRecord> ReadRecords(const std::string& path) {
  const auto header = ReadLogHeader(path)["header_bytes"].get<std::size_t>();
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(header));
  std::vector<LogRecord> out;
  LogRecord r;
  while (in.read(reinterpret_cast<char*>(&r), sizeof(r))) out.push_back(r);
  return out;
}

struct Outcome {
  LoopSummary summary;
  std::vector<LogRecord> log;
  std::vector<testing::WriteEvent> writes;
  std::int64_t reads = 0;
};

Outcome RunWithFault(const std::string& name, const FaultOptions& f, ClockSource clock,
                     double duration_s, double watchdog_s = 0.1,
                     const LogWriterOptions& lo = LogWriterOptions{}) {
  auto sim = Phantom();
  FaultDevice dev(*sim, f);
  testing::TestSpringDamper law(kStiffness_N_per_m, kDamping_Ns_per_m, 0.001);
  LoopOptions o;
  o.clock = clock;
  o.rate_hz = 1000.0;
  o.duration_s = duration_s;
  o.watchdog_s = watchdog_s;
  o.handle_signals = false;
  o.realtime.print_warnings = false;
  const std::string path = TempPath(name);
  Outcome out;
  {
    LogWriter log(path, nlohmann::json{{"test", name}}, lo);
    RealtimeLoop loop(dev, law, o, &log);
    out.summary = loop.Run();
    log.Close(out.summary.ToJson());
  }
  out.log = ReadRecords(path);
  out.writes = dev.writes;
  out.reads = dev.reads();
  std::remove(path.c_str());
  return out;
}

// Promises 1-3 for a fault detected in the tick that did read number `fault_read`.
void ExpectSafeStopAt(const Outcome& r, std::int64_t fault_read, StopReason reason,
                      const std::string& says) {
  const LoopSummary& s = r.summary;
  EXPECT_EQ(s.reason, reason) << s.message;
  EXPECT_NE(s.message.find(says), std::string::npos) << s.message;
  EXPECT_FALSE(s.usable);
  EXPECT_TRUE(s.force_zeroed);
  // 1. No read after the detecting tick; the last command is 0 N, sent before
  //    any further read, and no non-zero command follows the fault's read.
  EXPECT_EQ(r.reads, fault_read + 1);
  ASSERT_FALSE(r.writes.empty());
  EXPECT_EQ(r.writes.back().force_N, 0.0);
  EXPECT_EQ(r.writes.back().reads_before, fault_read + 1);
  // 3. Every tick up to and including the fault, in order, intact.
  ASSERT_EQ(r.log.size(), s.ticks);
  ASSERT_EQ(r.log.size(), static_cast<std::size_t>(fault_read + 1));
  for (std::size_t i = 0; i < r.log.size(); ++i) {
    ASSERT_TRUE(RecordIntact(r.log[i])) << "record " << i;
    ASSERT_EQ(r.log[i].tick, i) << "record " << i;
  }
  // The spring was pushing before the fault, so zeroing it is a real change.
  EXPECT_GT(std::fabs(r.log[static_cast<std::size_t>(fault_read) - 1].force_command_N), 0.1);
}

TEST(DeviceFaults, StallOfFiftyMillisecondsTripsTheWatchdogAndZeroesForce) {
  FaultOptions f;
  f.fault = Fault::kStall;
  f.stall_s = 0.05;
  const Outcome r = RunWithFault("stall", f, ClockSource::kLockstep, 1.0, /*watchdog_s=*/0.03);
  ExpectSafeStopAt(r, f.at_read, StopReason::kWatchdog, "no fresh device sample for");
  EXPECT_EQ(r.summary.read_timeouts, 1u);
  EXPECT_TRUE(r.log.back().flags & kFlagReadTimeout);
}

TEST(DeviceFaults, LateReportThenBurstLosesNoTickAndKeepsRunning) {
  // Device clock, 1 kHz reports; report 100 is 8 ms late, so the seven due
  // meanwhile arrive back to back. Below the watchdog this is not a fault:
  // every report is a tick, none is lost, the run completes.
  FaultOptions f;
  f.fault = Fault::kLate;
  f.stall_s = 0.008;
  f.paced = true;
  const Outcome r = RunWithFault("late", f, ClockSource::kDevice, 0.3);
  const LoopSummary& s = r.summary;
  EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
  EXPECT_EQ(s.samples, 300u);
  EXPECT_EQ(s.overruns, 0u);
  ASSERT_EQ(r.log.size(), 300u);
  for (std::size_t i = 0; i < r.log.size(); ++i) {
    ASSERT_TRUE(RecordIntact(r.log[i]));
    ASSERT_EQ(r.log[i].tick, i);
    ASSERT_EQ(r.log[i].flags & kFlagSequenceGap, 0u) << "record " << i;
  }
  const auto gap_ns = r.log[100].host_time_ns - r.log[99].host_time_ns;
  EXPECT_GE(gap_ns, 8'000'000);  // the late report
  // the burst: reports 101..107 fell due while 100 was late, so they arrive in
  // less than the 7 ms they take when paced
  EXPECT_LT(r.log[107].host_time_ns - r.log[100].host_time_ns, 7'000'000);
  EXPECT_EQ(r.writes.back().force_N, 0.0);
}

TEST(DeviceFaults, SmallSequenceJumpIsCountedAsLostReportsNotAFault) {
  FaultOptions f;
  f.fault = Fault::kSequenceJump;
  f.amount = 3;  // three reports lost on the bus
  const Outcome r = RunWithFault("seqsmall", f, ClockSource::kDevice, 0.3);
  EXPECT_EQ(r.summary.reason, StopReason::kCompleted) << r.summary.message;
  EXPECT_EQ(r.summary.overruns, 3u);
  ASSERT_EQ(r.log.size(), r.summary.ticks);
  EXPECT_TRUE(r.log[100].flags & kFlagSequenceGap);
  EXPECT_EQ(r.log[100].tick, 103u);  // the tick index is the report index
}

TEST(DeviceFaults, SequenceJumpBeyondTheWatchdogStopsTheLoop) {
  FaultOptions f;
  f.fault = Fault::kSequenceJump;
  f.amount = 500;  // more than watchdog_s · rate = 100 reports
  const Outcome r = RunWithFault("seqjump", f, ClockSource::kLockstep, 1.0);
  ExpectSafeStopAt(r, f.at_read, StopReason::kDeviceError, "sequence jumped");
}

TEST(DeviceFaults, RepeatedSequenceStopsTheLoop) {
  FaultOptions f;
  f.fault = Fault::kSequenceRepeat;
  const Outcome r = RunWithFault("seqrepeat", f, ClockSource::kLockstep, 1.0);
  ExpectSafeStopAt(r, f.at_read, StopReason::kDeviceError, "sequence repeated");
}

TEST(DeviceFaults, BackwardSequenceStopsTheLoop) {
  FaultOptions f;
  f.fault = Fault::kSequenceBack;
  f.amount = 50;
  const Outcome r = RunWithFault("seqback", f, ClockSource::kLockstep, 1.0);
  ExpectSafeStopAt(r, f.at_read, StopReason::kDeviceError, "sequence went back");
}

TEST(DeviceFaults, ImpossibleEncoderJumpZeroesForceInTheSameTick) {
  // 5 cm in one 1 ms sample is 50 m/s: no hand moves the handle like that.
  FaultOptions f;
  f.fault = Fault::kEncoderJump;
  f.amount = 0.05;
  const Outcome r = RunWithFault("encjump", f, ClockSource::kLockstep, 1.0);
  ExpectSafeStopAt(r, f.at_read, StopReason::kDeviceError, "position jumped");
  const LogRecord& last = r.log.back();
  EXPECT_EQ(last.force_command_N, 0.0);  // the fault tick itself commanded 0 N
  EXPECT_TRUE(last.flags & kFlagReadError);
  EXPECT_LT(last.force_law_N, -5.0);  // what the law wanted: -K · 5 cm = -10 N
}

TEST(DeviceFaults, EncoderCounterOverflowZeroesForceInTheSameTick) {
  FaultOptions f;
  f.fault = Fault::kEncoderOverflow;
  const Outcome r = RunWithFault("overflow", f, ClockSource::kLockstep, 1.0);
  ExpectSafeStopAt(r, f.at_read, StopReason::kDeviceError, "counter overflow");
  EXPECT_EQ(r.log.back().force_command_N, 0.0);
  EXPECT_EQ(r.log.back().encoder_counts, INT32_MIN);
}

TEST(DeviceFaults, NaNPositionZeroesForceInTheSameTick) {
  FaultOptions f;
  f.fault = Fault::kNaN;
  const Outcome r = RunWithFault("nan", f, ClockSource::kLockstep, 1.0);
  ExpectSafeStopAt(r, f.at_read, StopReason::kDeviceError, "non-finite position");
  EXPECT_EQ(r.log.back().force_command_N, 0.0);
  EXPECT_TRUE(std::isnan(r.log.back().x_hat_m));
}

TEST(DeviceFaults, InfinitePositionZeroesForceInTheSameTick) {
  FaultOptions f;
  f.fault = Fault::kInfinity;
  const Outcome r = RunWithFault("inf", f, ClockSource::kLockstep, 1.0);
  ExpectSafeStopAt(r, f.at_read, StopReason::kDeviceError, "non-finite position");
  EXPECT_EQ(r.log.back().force_command_N, 0.0);
}

TEST(DeviceFaults, DisappearingDeviceStopsWithDisconnected) {
  FaultOptions f;
  f.fault = Fault::kDisappear;
  const Outcome r = RunWithFault("gone", f, ClockSource::kLockstep, 1.0);
  ExpectSafeStopAt(r, f.at_read, StopReason::kDisconnected, "disconnected on read at tick 100");
  EXPECT_TRUE(r.log.back().flags & kFlagReadError);
}

TEST(DeviceFaults, FullDiskStopsTheLoopAndTheLogKeepsEveryWholeRecordUpToIt) {
  // A file-size limit stands in for a full disk (SIGXFSZ ignored, so the
  // kernel's EFBIG reaches the writer instead of killing the process). Room
  // for the 4 KiB header and 300 records and a bit: record 301 does not fit.
  ASSERT_NE(signal(SIGXFSZ, SIG_IGN), SIG_ERR);
  rlimit old{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
  LogWriterOptions lo;
  lo.header_bytes = 4096;
  rlimit lim = old;
  lim.rlim_cur = lo.header_bytes + 300 * sizeof(LogRecord) + 40;
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &lim), 0);
  // Host clock so the writer thread (10 ms flushes) runs while the loop does.
  const Outcome r = RunWithFault("diskfull", FaultOptions{}, ClockSource::kHost, 2.0, 0.1, lo);
  ASSERT_EQ(setrlimit(RLIMIT_FSIZE, &old), 0);
  const LoopSummary& s = r.summary;
  EXPECT_EQ(s.reason, StopReason::kLogFailed) << s.message;
  EXPECT_NE(s.message.find("disk full"), std::string::npos) << s.message;
  EXPECT_LT(s.ticks, 2000u);  // stopped, did not run on without a log
  EXPECT_EQ(r.writes.back().force_N, 0.0);
  EXPECT_EQ(r.writes.back().reads_before, r.reads);  // zeroed before any further read
  // The log: whole records only, in order, up to the first one that did not fit.
  ASSERT_GT(r.log.size(), 0u);
  ASSERT_LE(r.log.size(), 300u);
  ASSERT_LT(r.log.size(), s.ticks);
  for (std::size_t i = 0; i < r.log.size(); ++i) {
    ASSERT_TRUE(RecordIntact(r.log[i])) << "record " << i;
    if (i > 0) {
      ASSERT_GT(r.log[i].tick, r.log[i - 1].tick);
    }
  }
}

}  // namespace
}  // namespace hapticrig
