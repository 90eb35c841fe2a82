// Faults on the device path, injected on the device side of the emulated
// hidraw rig (tests/cpp/transport/emulated_hid_rig.h): the real-time loop
// (RealtimeLoop, device clock, spring-damper law F = -K x̂ - B v̂ with
// K = 200 N/m, the handle started 5 mm off centre, so it is pushed with
// 0.6-1 N where the faults start) runs on HidDevice through the real hidapi,
// the kernel file interface and the rig protocol, while EmulatedHidRig's report
// filter corrupts, drops, holds back or repeats what the emulated firmware
// writes into /dev/hidraw0. The host side is not wrapped: what it sees is what
// a faulty rig would send.
//
// For each fault the test checks the three promises of the safety design:
//  1. safe state within one tick of detection: no tick runs after the tick
//     that detects the fault, and the last command the device's firmware
//     received is 0 N. Counted on the device side: the firmware accepted
//     exactly one command per tick that wrote (every tick but a read
//     timeout) plus the loop's final zero, so nothing non-zero followed the
//     detecting tick;
//  2. the run says what happened (StopReason and a message naming the fault;
//     for rejected reports also the link's counters, by reason);
//  3. the log holds every tick up to and including the fault tick, read back
//     from the file, each record intact (checksum) and in order.
// Isolated malformed or repeated reports are not stops: rig/protocol.md has
// the receiver reject and count them (they never reach the control law), and
// a tick that saw only a malformed report commands 0 N for that tick.
//
// Clocks: the rig's lockstep clock (one STATE per COMMAND) where the fault is
// about content, so the run is the same on a loaded machine; its free-running
// 1 kHz clock where the fault is about timing (stall, late burst, a device
// stuck repeating or going back). The device disappearing is
// hid_emulated_loop.cc (LoopOnEmulatedHid.UnplugEndsWithZeroForceAndACompleteLog).
//
// Load: this runs on a shared 2-core machine. No assertion is on a duration;
// the only time limits are the loop's own watchdogs (0.5 s where the run must
// not stop, so only a half-second machine stall could trip them). The
// free-running faults start ten host ticks in (FaultStart), so a machine
// stall before them is unlikely; a free-running run that the machine's timing
// kept from testing its fault (the host fell behind by most of the watchdog
// before it, or the handle was too close to the centre to move during a gap)
// is recognised from its log and run again, at most three times (five for
// the 50 ms stall), saying so (RunFreeRunning). The emulated rig itself keeps
// the node's queue and the device clock consistent under load (see
// emulated_hid_rig.h).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "../transport/emulated_hid_rig.h"
#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/logging/log_writer.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/transport/hid_device.h"

namespace hapticrig {
namespace {

using testing::EmulatedHidRig;
using testing::EmulatedRigModel;
using testing::EmulatedRigTestLaw;
using testing::PlantBehindEncoder;
using Fate = EmulatedHidRig::ReportFate;

constexpr const char* kUri = "hid://1209:4852/EMU0001";
// The report the fault starts at: 70 ms into the run, near the first swing's
// extreme (x̂ ≈ -3 mm, F ≈ +0.6 N), so the force before the fault is not ~0.
constexpr std::uint32_t kFault = 70;
constexpr double kCountsPerM = 40000.0;  // EmulatedHidRig::DefaultDescription

// The emulated rig's device (40000 counts/m, 8 N clamp) on a light damped plant.
// ---- editing STATE reports on the device side --------------------------------

// Changes fields of a well-formed STATE report and re-encodes it (valid CRC).
void EditState(std::uint8_t* report, const std::function<void(hr_state_report&)>& edit) {
  hr_state_report s;
  if (hr_decode_state(report, HR_REPORT_SIZE, &s) != HR_OK) return;
  edit(s);
  hr_encode_state(&s, report);
}

void PutU32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
std::uint32_t GetU32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}
// Byte offsets of STATE fields (rig/protocol.md).
constexpr std::size_t kStatusAt = 2, kEchoAt = 8, kEncoderAt = 20, kMeasuredAt = 24,
                      kReservedAt = 28;

// Where a fault on the free-running rig starts: at the first report the
// firmware makes after it has applied the host's 10th command (the report's
// echoed host sequence), however late the loaded machine let the host start.
// Before it the firmware drives nothing (no command yet) or the spring's
// -0.7..-1 N (-K x̂ - B v̂ with the handle still within 0.5 mm of 5 mm), so
// the force at the fault does not depend on the timing; and the part of the
// run a machine stall could spoil before the fault is only ten ticks long.
// `at` is that report's number (= its sequence); the filter runs on the
// device thread, the test reads `at` once the rig has stopped.
constexpr std::uint32_t kNever = 0xFFFFFFFFu;
struct FaultStart {
  std::uint32_t at = kNever;
  /// Whether the fault is on for report k (deciding when it starts).
  bool On(std::uint32_t k, const std::uint8_t* report) {
    if (at == kNever && GetU32(report + kEchoAt) >= 10) at = k;
    return k >= at;
  }
};

// ---- one run -------------------------------------------------------------------

struct RigRun {
  EmulatedHidRig::Clock clock = EmulatedHidRig::Clock::kLockstep;
  EmulatedHidRig::ReportFilter filter;
  double duration_s = 0.3;
  double watchdog_s = 0.5;             // host: no fresh sample for this long stops
  // Host: longest wait in one Read. The lockstep rig answers every command, so
  // a read there only times out if the machine holds the device thread off
  // that long: 500 ms keeps such stalls from adding timeout ticks.
  int read_timeout_ms = 500;
  std::uint16_t device_watchdog_ms = 500;  // firmware: zero force after this silence
  LogWriterOptions log_options;
  rlimit* file_size_limit = nullptr;   // RLIMIT_FSIZE during the run (a full disk)
};

struct Outcome {
  LoopSummary summary;
  std::vector<LogRecord> log;     // read back from the file
  std::vector<LogRecord> pushed;  // what the loop handed the writer (its record buffer)
  RigLinkCounters link;
  EmulatedHidRig::Stats device;  // after the firmware took every command sent
  std::string device_error;      // HidDevice::last_error()
  nlohmann::json log_summary;    // the summary the log's header holds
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

Outcome RunOnRig(const std::string& name, const RigRun& setup) {
  PlantBehindEncoder plant(EmulatedRigModel(), 0.005);
  EmulatedHidRig::Options ro;
  ro.clock = setup.clock;
  ro.report_filter = setup.filter;
  EmulatedHidRig rig(ro, plant.Emulated());
  HidDeviceOptions ho;
  ho.read_timeout_ms = setup.read_timeout_ms;
  ho.watchdog_timeout_ms = setup.device_watchdog_ms;
  HidDevice dev(kUri, ho);
  SpringDamperLaw law(EmulatedRigTestLaw());
  LoopOptions o;
  o.clock = ClockSource::kDevice;
  o.duration_s = setup.duration_s;
  o.watchdog_s = setup.watchdog_s;
  o.handle_signals = false;
  o.realtime.print_warnings = false;
  const std::string path = ::testing::TempDir() + "/hidfault_" + name + "_" +
                           std::to_string(::getpid()) + ".hrlog";
  Outcome out;
  dev.Configure();
  dev.Activate();
  {
    // The limit covers the log's whole life (the writer reads it when it opens).
    rlimit old{};
    if (setup.file_size_limit != nullptr) {
      getrlimit(RLIMIT_FSIZE, &old);
      setrlimit(RLIMIT_FSIZE, setup.file_size_limit);
    }
    LogWriter log(path, {{"test", name}, {"device", {{"uri", kUri}}}}, setup.log_options);
    rig.Start();
    RealtimeLoop loop(dev, law, o, &log);
    out.pushed.reserve(static_cast<std::size_t>(setup.duration_s * 1000.0) + 16);
    loop.set_record_buffer(&out.pushed);
    out.summary = loop.Run();
    log.Close(out.summary.ToJson());
    if (setup.file_size_limit != nullptr) setrlimit(RLIMIT_FSIZE, &old);
  }
  out.link = dev.counters();
  out.device_error = dev.last_error();
  // A free-running firmware takes queued commands at its next 1 ms tick. The
  // x86 firmware logic drains at once; the compiled firmware on simavr drains
  // at the simulator's pace, which under the sanitizers on a loaded 2-core
  // machine is many times slower than real time (48 of 133 queued commands in
  // 5 s was seen), so the wait is generous: it ends as soon as all arrived.
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  do {
    out.device = rig.stats();
    if (out.device.commands.received >= out.link.commands_sent) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  } while (std::chrono::steady_clock::now() < until);
  dev.Shutdown();
  std::printf("[%s] %s  link: %s\n", name.c_str(), out.summary.Report().c_str(),
              FormatCounters(out.link).c_str());
  out.log = ReadRecords(path);
  out.log_summary = ReadLogHeader(path)["summary"];
  std::remove(path.c_str());
  return out;
}

// Promise 1 on the device side, and promise 3: every tick logged, intact, in order.
void ExpectZeroedAndLogged(const Outcome& r) {
  const LoopSummary& s = r.summary;
  EXPECT_TRUE(s.force_zeroed);
  // Every command arrived and was valid; the last is 0 N.
  EXPECT_EQ(r.link.commands_failed, 0u);
  EXPECT_EQ(r.device.commands.received, r.link.commands_sent);
  EXPECT_EQ(r.device.commands.accepted, r.link.commands_sent);
  EXPECT_EQ(r.device.last_host_sequence, r.link.commands_sent);
  EXPECT_EQ(r.device.requested_units, 0);
  // One command per tick that wrote (a read timeout writes nothing), plus the
  // final zero: no tick ran, and nothing was sent, after the stopping tick.
  EXPECT_EQ(r.link.commands_sent, s.ticks - s.read_timeouts + 1);
  ASSERT_EQ(r.log.size(), s.ticks);
  ASSERT_EQ(r.pushed.size(), s.ticks);
  for (std::size_t i = 0; i < r.log.size(); ++i) {
    ASSERT_TRUE(RecordIntact(r.log[i])) << "record " << i;
    ASSERT_EQ(std::memcmp(&r.log[i], &r.pushed[i], sizeof(LogRecord)), 0) << "record " << i;
    if (i > 0) {
      ASSERT_GE(r.log[i].tick, r.log[i - 1].tick) << "record " << i;
      ASSERT_GT(r.log[i].host_time_ns, r.log[i - 1].host_time_ns) << "record " << i;
    }
  }
  EXPECT_EQ(r.log_summary["reason"], ToString(s.reason));
}

// Index of the last record of a fresh sample with a device sequence below `seq`.
std::size_t LastFreshBefore(const Outcome& r, std::uint32_t seq) {
  std::size_t at = r.log.size();
  for (std::size_t i = 0; i < r.log.size(); ++i) {
    const bool fresh = (r.log[i].flags & (kFlagReadTimeout | kFlagReadError)) == 0;
    if (fresh && r.log[i].sequence < seq) at = i;
  }
  return at;
}

// The spring was pushing just before the fault, so zeroing it is a real change.
void ExpectPushingBefore(const Outcome& r, std::uint32_t seq) {
  const std::size_t i = LastFreshBefore(r, seq);
  ASSERT_LT(i, r.log.size()) << "no sample before report " << seq;
  std::printf("  force commanded before the fault (report %u): %.3f N\n", r.log[i].sequence,
              r.log[i].force_command_N);
  EXPECT_GT(std::fabs(r.log[i].force_command_N), 0.1) << "record " << i;
}

// The same for the free-running rig, whose trajectory depends on the
// machine's timing (a host held off leaves the last force on for longer, so
// the handle may be near the centre when the fault comes): some tick before
// the fault pushed with more than 0.5 N (the first ones push -0.7..-1 N; the
// very first is left out, its B v̂ term sees the step from x̂ = 0 to 5 mm).
void ExpectPushedBefore(const Outcome& r, std::uint32_t seq) {
  double max_N = 0.0;
  for (std::size_t i = 1; i < r.log.size(); ++i) {
    const LogRecord& rec = r.log[i];
    const bool fresh = (rec.flags & (kFlagReadTimeout | kFlagReadError)) == 0;
    if (fresh && rec.sequence < seq) max_N = std::max(max_N, std::fabs(rec.force_command_N));
  }
  const std::size_t i = LastFreshBefore(r, seq);
  ASSERT_LT(i, r.log.size()) << "no sample before report " << seq;
  std::printf("  force commanded before the fault (report %u): %.3f N (largest %.3f N)\n",
              r.log[i].sequence, r.log[i].force_command_N, max_N);
  EXPECT_GT(max_N, 0.5);
}

void ExpectStop(const Outcome& r, StopReason reason, const std::string& says) {
  EXPECT_EQ(r.summary.reason, reason) << r.summary.message;
  EXPECT_NE(r.summary.message.find(says), std::string::npos) << r.summary.message;
  EXPECT_FALSE(r.summary.usable);
  ExpectZeroedAndLogged(r);
}

// ---- timing faults (free-running device clock) ---------------------------------

// Whether the host kept up with the free-running rig until report `fault`:
// it used report fault-1 (the newest before the fault) and no two of its
// samples before that were more than `max_gap` reports apart. If not, the
// machine held the loop off (this runs on a shared 2-core machine) and the
// run may have stopped, correctly, for that instead of the injected fault.
bool HostKeptUpUntil(const Outcome& r, std::uint32_t fault, std::uint32_t max_gap) {
  bool used_last = false;
  std::uint32_t prev = 0;
  bool have_prev = false;
  for (const LogRecord& rec : r.log) {
    if (rec.flags & (kFlagReadTimeout | kFlagReadError)) continue;
    if (rec.sequence >= fault) break;
    if (have_prev && rec.sequence - prev > max_gap) return false;
    prev = rec.sequence;
    have_prev = true;
    used_last = rec.sequence == fault - 1;
  }
  return used_last;
}

// Runs a free-running scenario whose fault starts at `start`. A run that
// does not test the fault because of the machine's own timing (`tests`
// false; `why` says what it needs) is run again, at most `attempts` times in
// all, and said so. What is asserted is always the last run.
Outcome RunFreeRunning(const std::string& name, const RigRun& su, FaultStart* start,
                       const std::function<bool(const Outcome&)>& tests, const char* why,
                       int attempts = 3) {
  Outcome r;
  for (int attempt = 1; attempt <= attempts; ++attempt) {
    start->at = kNever;
    r = RunOnRig(name, su);
    if (start->at != kNever && tests(r)) break;
    std::printf("  [%s] this run does not test the fault (%s; machine load): attempt %d of %d\n",
                name.c_str(), why, attempt, attempts);
  }
  return r;
}

// For faults that stop on a watchdog-scale limit: the host must have kept
// up until the fault (HostKeptUpUntil, max gap 80 % of the watchdog).
Outcome RunWatchdogFault(const std::string& name, const RigRun& su, FaultStart* start,
                         int attempts = 3) {
  const auto max_gap = static_cast<std::uint32_t>(su.watchdog_s * 1000.0 * 0.8);
  return RunFreeRunning(
      name, su, start,
      [start, max_gap](const Outcome& r) { return HostKeptUpUntil(r, start->at, max_gap); },
      "the host must keep up until the fault, within 80 % of its watchdog", attempts);
}

TEST(HidDeviceFaults, StallOfFiftyMillisecondsTripsTheHostWatchdogAndZeroesForce) {
  // The firmware keeps running but sends no STATE report for 200 ms from
  // the fault on (FaultStart). The host's 50 ms watchdog must trip during the
  // silence (its 10 ms reads time out meanwhile); the firmware's own watchdog
  // is 500 ms, so the zero force on the device is the host's doing.
  FaultStart start;
  RigRun su;
  su.clock = EmulatedHidRig::Clock::kFreeRunning;
  su.filter = [&start](std::uint32_t k, std::uint8_t* rep) {
    return start.On(k, rep) && k < start.at + 200 ? Fate::kDrop : Fate::kSend;
  };
  su.duration_s = 1.0;
  su.watchdog_s = 0.05;
  su.read_timeout_ms = 10;
  // A 50 ms limit is tight on a loaded machine: up to five attempts.
  const Outcome r = RunWatchdogFault("stall", su, &start, /*attempts=*/5);
  ASSERT_NE(start.at, kNever);
  ExpectStop(r, StopReason::kWatchdog, "no fresh device sample for");
  ExpectPushedBefore(r, start.at);
  // Tripped by this stall: the newest sample is the last report before it,
  // and the ticks after it are timeouts, the last one the detecting tick.
  const std::size_t last = LastFreshBefore(r, start.at + 200);
  ASSERT_LT(last, r.log.size());
  EXPECT_EQ(r.log[last].sequence, start.at - 1);
  ASSERT_GT(r.log.size(), last + 1);
  for (std::size_t i = last + 1; i < r.log.size(); ++i) {
    EXPECT_TRUE(r.log[i].flags & kFlagReadTimeout) << "record " << i;
  }
  EXPECT_GE(r.summary.read_timeouts, 4u);  // >= 50 ms of 10 ms reads
  EXPECT_GT(r.device.states_dropped, 0u);
}

TEST(HidDeviceFaults, LateReportsThenABurstAreDrainedTheNewestUsedAndTheRunGoesOn) {
  // Eight reports from the fault on (FaultStart) are held back and arrive
  // together with the ninth: 8 ms late, then a burst of nine. Below the
  // watchdog this is not a fault: the host drains the burst and uses the
  // newest, the eight older ones are counted stale and as reports without a
  // tick, nothing is lost.
  FaultStart start;
  RigRun su;
  su.clock = EmulatedHidRig::Clock::kFreeRunning;
  su.filter = [&start](std::uint32_t k, std::uint8_t* rep) {
    return start.On(k, rep) && k < start.at + 8 ? Fate::kHold : Fate::kSend;
  };
  su.duration_s = 0.6;  // room for the fault however late the host gets going
  const Outcome r = RunOnRig("burst", su);
  const std::uint32_t f = start.at;
  ASSERT_NE(f, kNever);
  const LoopSummary& s = r.summary;
  EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
  ExpectZeroedAndLogged(r);
  EXPECT_EQ(r.device.states_held, 8u);
  // Late is not lost: a report is lost only if the node's queue was full
  // (this shared machine held the host off for > 32 ms), or, when the
  // machine also starves the kernel's tty worker, if the pty that plays the
  // node split it and the host rejected the pieces; none is one of the
  // burst's, and none reached the law.
  EXPECT_LE(r.link.lost, r.device.states_not_delivered + r.link.rejected_total);
  EXPECT_EQ(r.link.rejected_total, r.link.rejected[HR_ERR_SHORT] + r.link.rejected[HR_ERR_LONG] +
                                       r.link.rejected[HR_ERR_REPORT_ID] +
                                       r.link.rejected[HR_ERR_VERSION] +
                                       r.link.rejected[HR_ERR_CHECKSUM]);
  EXPECT_GE(r.link.stale_drained, 8u);  // more if the host was also late itself
  EXPECT_EQ(r.link.accepted, r.link.samples_used + r.link.stale_drained);
  // Loop accounting: every report is either a tick's sample or counted.
  EXPECT_EQ(s.samples + s.overruns, s.deadlines_elapsed);
  EXPECT_EQ(s.ticks, s.samples + s.read_timeouts + s.protocol_errors);
  EXPECT_GE(s.overruns, 8u);
  // None of the held-back reports reached the law; the sample after the gap
  // is the burst's newest (or newer) and is flagged as a sequence gap.
  bool after = false;
  for (const LogRecord& rec : r.log) {
    if (rec.flags & (kFlagReadTimeout | kFlagReadError)) continue;
    EXPECT_FALSE(rec.sequence >= f && rec.sequence < f + 8) << rec.sequence;
    if (!after && rec.sequence >= f + 8) {
      after = true;
      EXPECT_TRUE(rec.flags & kFlagSequenceGap);
    }
  }
  EXPECT_TRUE(after);
}

TEST(HidDeviceFaults, StallBelowTheWatchdogIsRiddenThroughAndTheMotionMeanwhileIsNoFault) {
  // 200 reports from the fault on (FaultStart) lost while the firmware keeps
  // driving the last command, about -0.8 N on the 0.1 kg handle: it travels
  // about 13 cm (x = a t² / 2 with a = 8 m/s², t = 0.2 s, less the damping)
  // in those 201 report periods, < 1 m/s on average. Below the 0.5 s watchdog
  // this is not a stop: the 200 are counted lost, and the step over the gap
  // is judged over the 201 periods it took, not as one 1 ms sample (13 cm in
  // 1 ms would be 130 m/s, an encoder fault: before this test the safety
  // monitor stopped here).
  FaultStart start;
  RigRun su;
  su.clock = EmulatedHidRig::Clock::kFreeRunning;
  su.filter = [&start](std::uint32_t k, std::uint8_t* rep) {
    return start.On(k, rep) && k < start.at + 200 ? Fate::kDrop : Fate::kSend;
  };
  su.duration_s = 0.6;  // room for the fault and the run after it
  // The step must be one the old check got wrong (> 20 mm): with the
  // machine's timing the handle may be near the centre when the gap comes,
  // and the held force too small to move it that far.
  auto step_over_gap_m = [](const Outcome& r, std::uint32_t f) {
    const std::size_t before = LastFreshBefore(r, f);
    for (std::size_t i = before + 1; i < r.log.size(); ++i) {
      if (!(r.log[i].flags & (kFlagReadTimeout | kFlagReadError))) {
        return r.log[i].x_hat_m - r.log[before].x_hat_m;
      }
    }
    return 0.0;
  };
  const Outcome r = RunFreeRunning(
      "gap", su, &start,
      [&](const Outcome& o) {
        return LastFreshBefore(o, start.at) < o.log.size() &&
               std::fabs(step_over_gap_m(o, start.at)) > 0.02;
      },
      "the handle must move > 2 cm during the gap");
  const std::uint32_t f = start.at;
  ASSERT_NE(f, kNever);
  const LoopSummary& s = r.summary;
  EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
  ExpectZeroedAndLogged(r);
  EXPECT_EQ(r.device.states_dropped, 200u);
  EXPECT_GE(r.link.lost, 200u);
  EXPECT_LE(r.link.lost, 200u + r.device.states_not_delivered + r.link.rejected_total);
  EXPECT_EQ(s.samples + s.overruns, s.deadlines_elapsed);
  // The samples either side of the gap: the handle really moved that far.
  const std::size_t before = LastFreshBefore(r, f);
  ASSERT_LT(before, r.log.size());
  std::size_t after = before + 1;
  while (after < r.log.size() && (r.log[after].flags & (kFlagReadTimeout | kFlagReadError))) {
    ++after;
  }
  ASSERT_LT(after, r.log.size());
  EXPECT_GE(r.log[after].sequence, f + 200);
  EXPECT_TRUE(r.log[after].flags & kFlagSequenceGap);
  const double step_m = r.log[after].x_hat_m - r.log[before].x_hat_m;
  const double periods = r.log[after].sequence - r.log[before].sequence;
  std::printf("  step over the gap: %.1f mm in %.0f report periods (%.2f m/s)\n", step_m * 1e3,
              periods, std::fabs(step_m) / (periods * 0.001));
  EXPECT_GT(std::fabs(step_m), 20.0 * 0.001);  // more than 20 m/s for one 1 ms sample
  EXPECT_LT(std::fabs(step_m) / (periods * 0.001), 20.0);  // within the plausible speed
}

TEST(HidDeviceFaults, DeviceStuckRepeatingOneReportTripsTheWatchdog) {
  // From the fault on (FaultStart) every report carries the sequence of the
  // one before it again (a firmware that stopped counting): all are
  // duplicates, rejected and counted, none is a fresh sample, so the host
  // watchdog stops the run.
  FaultStart start;
  RigRun su;
  su.clock = EmulatedHidRig::Clock::kFreeRunning;
  su.filter = [&start](std::uint32_t k, std::uint8_t* rep) {
    if (start.On(k, rep)) {
      EditState(rep, [&start](hr_state_report& s) { s.sequence = start.at - 1; });
    }
    return Fate::kSend;
  };
  su.duration_s = 1.0;
  su.watchdog_s = 0.1;
  const Outcome r = RunWatchdogFault("stuck", su, &start);
  ASSERT_NE(start.at, kNever);
  ExpectStop(r, StopReason::kWatchdog, "no fresh device sample for");
  ExpectPushedBefore(r, start.at);
  EXPECT_EQ(r.log[LastFreshBefore(r, kNever)].sequence, start.at - 1);
  EXPECT_GT(r.link.rejected[HR_ERR_DUPLICATE], 0u);
  EXPECT_NE(FormatCounters(r.link).find("duplicate sequence: "), std::string::npos);
  // The stop message says why no fresh sample came (Device::Diagnostics).
  EXPECT_NE(r.summary.message.find("; device: "), std::string::npos) << r.summary.message;
  EXPECT_NE(r.summary.message.find("duplicate sequence: "), std::string::npos);
}

TEST(HidDeviceFaults, SequenceGoingBackIsOutOfOrderAndNeverReachesTheLaw) {
  // From the fault on (FaultStart) the sequence is 1000 lower (a counter
  // that jumped back, as after a firmware restart). Every such report is older than the newest
  // accepted one: rejected as out of order, never used. No fresh sample
  // follows, so the host watchdog stops the run.
  FaultStart start;
  RigRun su;
  su.clock = EmulatedHidRig::Clock::kFreeRunning;
  su.filter = [&start](std::uint32_t k, std::uint8_t* rep) {
    if (start.On(k, rep)) EditState(rep, [](hr_state_report& s) { s.sequence -= 1000; });
    return Fate::kSend;
  };
  su.duration_s = 1.0;
  su.watchdog_s = 0.1;
  const Outcome r = RunWatchdogFault("back", su, &start);
  ASSERT_NE(start.at, kNever);
  ExpectStop(r, StopReason::kWatchdog, "no fresh device sample for");
  ExpectPushedBefore(r, start.at);
  EXPECT_EQ(r.log[LastFreshBefore(r, kNever)].sequence, start.at - 1);
  EXPECT_GT(r.link.rejected[HR_ERR_OUT_OF_ORDER], 0u);
  EXPECT_NE(FormatCounters(r.link).find("out-of-order sequence: "), std::string::npos);
  EXPECT_NE(r.summary.message.find("out-of-order sequence: "), std::string::npos)
      << r.summary.message;
}

// ---- content faults (lockstep device clock) -----------------------------------

TEST(HidDeviceFaults, RepeatedReportIsRejectedAsADuplicateAndTheRunGoesOn) {
  // Report 70 arrives twice, byte for byte (a replay): the copy is rejected
  // and counted; the run is unaffected.
  RigRun su;
  su.filter = [](std::uint32_t k, std::uint8_t*) {
    return k == kFault ? Fate::kSendTwice : Fate::kSend;
  };
  const Outcome r = RunOnRig("repeat", su);
  const LoopSummary& s = r.summary;
  EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
  ExpectZeroedAndLogged(r);
  EXPECT_EQ(r.device.states_doubled, 1u);
  EXPECT_EQ(r.link.rejected[HR_ERR_DUPLICATE], 1u);
  EXPECT_EQ(r.link.rejected_total, 1u);
  EXPECT_EQ(r.link.lost, 0u);
  EXPECT_EQ(s.samples, 300u);
  EXPECT_EQ(s.overruns, 0u);
  ASSERT_EQ(r.log.size(), 300u);
  for (std::size_t i = 0; i < r.log.size(); ++i) EXPECT_EQ(r.log[i].sequence, i);
}

TEST(HidDeviceFaults, SmallSequenceJumpIsCountedAsLostReportsNotAFault) {
  // The sequence jumps by 4 at report 70 (three reports lost on the bus):
  // accepted, the three counted lost and as reports without a tick.
  RigRun su;
  su.filter = [](std::uint32_t k, std::uint8_t* rep) {
    if (k >= kFault) EditState(rep, [](hr_state_report& s) { s.sequence += 3; });
    return Fate::kSend;
  };
  const Outcome r = RunOnRig("seqsmall", su);
  const LoopSummary& s = r.summary;
  EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
  ExpectZeroedAndLogged(r);
  EXPECT_EQ(r.link.lost, 3u);
  EXPECT_EQ(s.overruns, 3u);
  EXPECT_EQ(s.samples + s.overruns, s.deadlines_elapsed);
  ASSERT_GT(r.log.size(), kFault);
  EXPECT_EQ(r.log[kFault].sequence, kFault + 3);
  EXPECT_EQ(r.log[kFault].tick, kFault + 3);  // the tick index is the report index
  EXPECT_TRUE(r.log[kFault].flags & kFlagSequenceGap);
  EXPECT_FALSE(r.log[kFault - 1].flags & kFlagSequenceGap);
}

TEST(HidDeviceFaults, SequenceJumpBeyondTheWatchdogStopsTheLoop) {
  // +500 at report 70: more reports missing than the 0.1 s watchdog allows
  // (100) is a device fault, not loss.
  RigRun su;
  su.filter = [](std::uint32_t k, std::uint8_t* rep) {
    if (k >= kFault) EditState(rep, [](hr_state_report& s) { s.sequence += 500; });
    return Fate::kSend;
  };
  su.watchdog_s = 0.1;
  const Outcome r = RunOnRig("seqjump", su);
  ExpectStop(r, StopReason::kDeviceError, "device report sequence jumped");
  ExpectPushingBefore(r, kFault);
  ASSERT_EQ(r.log.size(), kFault + 1u);  // ticks 0..69 and the fault tick
  EXPECT_EQ(r.log.back().sequence, kFault + 500);
}

TEST(HidDeviceFaults, ImpossibleEncoderJumpZeroesForceInTheSameTick) {
  // +5 cm (2000 counts) in one 1 ms report is 50 m/s: no hand does that.
  RigRun su;
  su.filter = [](std::uint32_t k, std::uint8_t* rep) {
    if (k >= kFault) EditState(rep, [](hr_state_report& s) { s.encoder_counts += 2000; });
    return Fate::kSend;
  };
  const Outcome r = RunOnRig("encjump", su);
  ExpectStop(r, StopReason::kDeviceError, "position jumped");
  ExpectPushingBefore(r, kFault);
  ASSERT_EQ(r.log.size(), kFault + 1u);
  const LogRecord& last = r.log.back();
  EXPECT_EQ(last.sequence, kFault);
  EXPECT_EQ(last.force_command_N, 0.0);  // the fault tick itself commanded 0 N
  EXPECT_TRUE(last.flags & kFlagReadError);
  EXPECT_LT(last.force_law_N, -5.0);  // what the law wanted: about -K · 5 cm = -10 N
}

TEST(HidDeviceFaults, EncoderCounterAtTheInt32LimitZeroesForceInTheSameTick) {
  // The i32 count at its top, and wrapped to the bottom: 53.7 km from the
  // handle's last position in one report, an encoder or counter fault.
  for (const std::int32_t counts :
       {std::numeric_limits<std::int32_t>::max(), std::numeric_limits<std::int32_t>::min()}) {
    SCOPED_TRACE(counts);
    RigRun su;
    su.filter = [counts](std::uint32_t k, std::uint8_t* rep) {
      if (k == kFault) EditState(rep, [counts](hr_state_report& s) { s.encoder_counts = counts; });
      return Fate::kSend;
    };
    const Outcome r = RunOnRig("i32", su);
    ExpectStop(r, StopReason::kDeviceError, "encoder fault or counter overflow");
    ExpectPushingBefore(r, kFault);
    ASSERT_EQ(r.log.size(), kFault + 1u);
    EXPECT_EQ(r.log.back().encoder_counts, counts);
    EXPECT_EQ(r.log.back().force_command_N, 0.0);
    EXPECT_NEAR(r.log.back().x_hat_m, counts / kCountsPerM, 1e-6);
  }
}

// One malformed STATE report: how to break it and the reason it is rejected for.
struct Malformation {
  const char* name;
  hr_reason reason;
  std::function<void(std::uint8_t*)> apply;
};

std::vector<Malformation> Malformations() {
  return {
      {"bit flip (CRC not updated)", HR_ERR_CHECKSUM,
       [](std::uint8_t* p) { p[kEncoderAt + 2] ^= 0x01; }},
      {"undefined status bit", HR_ERR_RESERVED,
       [](std::uint8_t* p) {
         p[kStatusAt + 1] |= 0x80;
         EmulatedHidRig::Reseal(p);
       }},
      {"reserved byte", HR_ERR_RESERVED,
       [](std::uint8_t* p) {
         p[kReservedAt + 12] = 0xA5;
         EmulatedHidRig::Reseal(p);
       }},
      {"measured force without MEASURED_FORCE_VALID", HR_ERR_FIELD_RANGE,
       [](std::uint8_t* p) {
         PutU32(p + kMeasuredAt, 5000);  // 5 N
         EmulatedHidRig::Reseal(p);
       }},
      {"unknown protocol version", HR_ERR_VERSION,
       [](std::uint8_t* p) {
         p[1] = HR_PROTOCOL_VERSION + 1;
         EmulatedHidRig::Reseal(p);
       }},
      {"wrong report ID", HR_ERR_REPORT_ID,
       [](std::uint8_t* p) {
         p[0] = HR_REPORT_ID_DESCRIPTION;
         EmulatedHidRig::Reseal(p);
       }},
  };
}

// The malformed report also moves the encoder by +1 m (40000 counts): had it
// reached the law, the safety monitor would stop the run on the jump and the
// log would hold the count.
void BreakReport(std::uint8_t* p, const Malformation& m) {
  PutU32(p + kEncoderAt, GetU32(p + kEncoderAt) + static_cast<std::uint32_t>(kCountsPerM));
  EmulatedHidRig::Reseal(p);
  m.apply(p);
}

TEST(HidDeviceFaults, OneMalformedReportIsRejectedCountedAndZeroesThatTickOnly) {
  for (const Malformation& m : Malformations()) {
    SCOPED_TRACE(m.name);
    RigRun su;
    std::int32_t broken_counts = 0;
    su.filter = [&m, &broken_counts](std::uint32_t k, std::uint8_t* rep) {
      if (k == kFault) {
        BreakReport(rep, m);
        broken_counts = static_cast<std::int32_t>(GetU32(rep + kEncoderAt));
      }
      return Fate::kSend;
    };
    const Outcome r = RunOnRig("malformed", su);
    const LoopSummary& s = r.summary;
    EXPECT_EQ(s.reason, StopReason::kCompleted) << s.message;
    ExpectZeroedAndLogged(r);
    // Counted under its reason, and nothing else went wrong.
    EXPECT_EQ(r.link.rejected[m.reason], 1u) << FormatCounters(r.link);
    EXPECT_EQ(r.link.rejected_total, 1u);
    EXPECT_NE(FormatCounters(r.link).find(std::string(hr_reason_name(m.reason)) + ": 1"),
              std::string::npos);
    EXPECT_EQ(s.protocol_errors, 1u);
    EXPECT_EQ(r.link.lost, 1u);  // its sequence number was never accepted
    EXPECT_EQ(s.samples + s.overruns, s.deadlines_elapsed);
    // The tick that saw it commanded 0 N; it never reached the law.
    ASSERT_GT(r.log.size(), kFault + 1u);
    const LogRecord& bad = r.log[kFault];
    EXPECT_TRUE(bad.flags & kFlagReadError);
    EXPECT_EQ(bad.force_command_N, 0.0);
    EXPECT_EQ(bad.force_law_N, 0.0);
    EXPECT_EQ(r.log[kFault + 1].sequence, kFault + 1);
    EXPECT_GT(std::fabs(r.log[kFault - 1].force_command_N), 0.1);
    for (const LogRecord& rec : r.log) {
      ASSERT_NE(rec.encoder_counts, broken_counts);
      ASSERT_LT(std::fabs(rec.x_hat_m), 0.01);
      ASSERT_TRUE(std::isnan(rec.measured_force_N));
    }
  }
}

TEST(HidDeviceFaults, PersistentlyMalformedReportsStopTheLoopWithForceZeroFromTheFirst) {
  // Every report from 70 on fails its CRC: each such tick commands 0 N; the
  // fourth in a row (max_consecutive_protocol_errors = 3) stops the run.
  RigRun su;
  su.filter = [](std::uint32_t k, std::uint8_t* rep) {
    if (k >= kFault) rep[kEncoderAt] ^= 0x10;
    return Fate::kSend;
  };
  const Outcome r = RunOnRig("crcstream", su);
  ExpectStop(r, StopReason::kDeviceError, "device protocol error on read");
  ExpectPushingBefore(r, kFault);
  EXPECT_NE(r.device_error.find("only malformed reports arrived"), std::string::npos)
      << r.device_error;
  EXPECT_EQ(r.link.rejected[HR_ERR_CHECKSUM], 4u);
  EXPECT_EQ(r.summary.protocol_errors, 4u);
  // The stop message names the rejection, and the log's summary keeps it.
  EXPECT_NE(r.summary.message.find("checksum mismatch: 4"), std::string::npos)
      << r.summary.message;
  EXPECT_EQ(r.log_summary.value("message", ""), r.summary.message);
  ASSERT_EQ(r.log.size(), kFault + 4u);
  for (std::size_t i = kFault; i < r.log.size(); ++i) {
    EXPECT_TRUE(r.log[i].flags & kFlagReadError) << "record " << i;
    EXPECT_EQ(r.log[i].force_command_N, 0.0) << "record " << i;
  }
}

// ---- a device that describes itself with impossible numbers --------------------

TEST(HidDeviceFaults, DescriptionWithNonFiniteOrOutOfRangeFieldsIsRefusedBeforeAnyForce) {
  // The only floating-point fields on the wire are in the DESCRIPTION feature
  // report (the scale factors x̂ and F are computed with). A NaN or infinite
  // scale, or a zero clamp or period, must stop the session at Configure:
  // Run() throws before its first tick and the device never gets a command.
  struct Case {
    const char* name;
    std::function<void(std::uint8_t*)> apply;
  };
  const std::vector<Case> cases = {
      {"NaN counts per metre", [](std::uint8_t* p) { PutU32(p + 4, 0x7FC00000u); }},
      {"infinite newtons per unit", [](std::uint8_t* p) { PutU32(p + 8, 0x7F800000u); }},
      {"zero max force", [](std::uint8_t* p) { p[12] = p[13] = 0; }},
      {"zero report period", [](std::uint8_t* p) { p[2] = p[3] = 0; }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    PlantBehindEncoder plant(EmulatedRigModel(), 0.005);
    EmulatedHidRig::Options ro;
    ro.description_filter = [&c](std::uint8_t* p) {
      c.apply(p);
      EmulatedHidRig::Reseal(p);
    };
    EmulatedHidRig rig(ro, plant.Emulated());
    HidDevice dev(kUri);
    SpringDamperLaw law(EmulatedRigTestLaw());
    LoopOptions o;
    o.clock = ClockSource::kDevice;
    o.handle_signals = false;
    RealtimeLoop loop(dev, law, o);
    std::string what;
    try {
      loop.Run();
    } catch (const std::runtime_error& e) {
      what = e.what();
    }
    EXPECT_NE(what.find("description feature report rejected (field out of range"),
              std::string::npos)
        << what;
    EXPECT_EQ(dev.state(), LifecycleState::kUnconfigured);
    EXPECT_EQ(rig.stats().feature_reads, 1u);
    EXPECT_EQ(rig.stats().commands.received, 0u);
    EXPECT_EQ(rig.stats().output_units, 0);
  }
}

// ---- the log's disk fills up ---------------------------------------------------

TEST(HidDeviceFaults, FullDiskStopsTheLoopAndTheLogKeepsEveryWholeRecordUpToIt) {
  // A file-size limit stands in for a full disk (SIGXFSZ ignored, so the
  // kernel's EFBIG reaches the writer instead of killing the process): room
  // for the 4 KiB header, 20 records and a bit. The free-running rig's
  // 1 kHz reports pace the loop, so the writer thread (10 ms flushes) runs
  // while it does; 10 s planned, so the disk fills however slowly a loaded
  // machine lets the loop tick.
  ASSERT_NE(signal(SIGXFSZ, SIG_IGN), SIG_ERR);
  RigRun su;
  su.clock = EmulatedHidRig::Clock::kFreeRunning;
  su.duration_s = 10.0;
  su.log_options.header_bytes = 4096;
  rlimit lim{};
  ASSERT_EQ(getrlimit(RLIMIT_FSIZE, &lim), 0);
  lim.rlim_cur = su.log_options.header_bytes + 20 * sizeof(LogRecord) + 40;
  su.file_size_limit = &lim;
  const Outcome r = RunOnRig("diskfull", su);
  const LoopSummary& s = r.summary;
  EXPECT_EQ(s.reason, StopReason::kLogFailed) << s.message;
  EXPECT_NE(s.message.find("disk full"), std::string::npos) << s.message;
  EXPECT_FALSE(s.usable);
  EXPECT_LT(s.ticks, 10000u);  // stopped, did not run on without a log
  // Promise 1 as for the other faults (the log check is below: it is short).
  EXPECT_EQ(r.device.commands.accepted, r.link.commands_sent);
  EXPECT_EQ(r.device.requested_units, 0);
  EXPECT_EQ(r.link.commands_sent, s.ticks - s.read_timeouts + 1);
  // The log: whole records only, in order, up to the first one that did not
  // fit: exactly the first records the loop handed the writer.
  ASSERT_GT(r.log.size(), 0u);
  ASSERT_LE(r.log.size(), 20u);
  ASSERT_LT(r.log.size(), s.ticks);
  ASSERT_EQ(r.pushed.size(), s.ticks);
  for (std::size_t i = 0; i < r.log.size(); ++i) {
    ASSERT_TRUE(RecordIntact(r.log[i])) << "record " << i;
    ASSERT_EQ(std::memcmp(&r.log[i], &r.pushed[i], sizeof(LogRecord)), 0) << "record " << i;
  }
  std::printf("  log holds %zu of %llu ticks (%zu-byte limit)\n", r.log.size(),
              static_cast<unsigned long long>(s.ticks), static_cast<std::size_t>(lim.rlim_cur));
  EXPECT_GT(std::fabs(r.log.front().force_command_N), 0.1);  // the spring was pushing
}

}  // namespace
}  // namespace hapticrig
