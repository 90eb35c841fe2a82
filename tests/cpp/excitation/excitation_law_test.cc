// The identification excitation through the real-time loop:
//  - ExcitationLaw plays u_k sample by sample plus the centring spring
//    F_centre = -K_c d (soft wall beyond 0.7 R), clipped at the limit, and on
//    leaving ±R commands zero and stops the loop;
//  - ActuatorNoiseDevice adds the unrecorded force noise below the loop
//    (never to a safety-stop zero);
//  - the loop's in-memory record and its log file are the same records, and
//    the identification record read back from the log equals the one built
//    from memory, so the fit sees the same data either way.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/excitation/excitation.h"
#include "hapticrig/excitation/excitation_law.h"
#include "hapticrig/sysid/record_from_log.h"
#include "../sysid/reference_mass.h"

namespace hapticrig::sysid {
namespace {

constexpr double kT = 0.001;

// A fresh directory under the system temp dir, removed at scope exit.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "hr-exclaw-XXXXXX").string();
    path_ = ::mkdtemp(tmpl.data());
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// The device under the noise wrapper: a frictionless mass whose written
// forces are kept so that the test can see what reached the actuator.
class ForceRecordingMass : public Device {
 public:
  DeviceInfo Info() const override {
    DeviceInfo i;
    i.uri = "test://force-recording-mass";
    i.kind = "sim";
    i.period_s = kT;
    return i;
  }
  std::vector<double> written;

 protected:
  void DoConfigure() override {}
  IoStatus DoRead(DeviceSample* out) noexcept override {
    v_ += f_ / 0.1 * kT;
    x_ += v_ * kT;
    out->position_m = x_;
    out->sequence = ++sequence_;
    return IoStatus::kOk;
  }
  IoStatus DoWrite(double f) noexcept override {
    f_ = f;
    written.push_back(f);
    return IoStatus::kOk;
  }

 private:
  double x_ = 0.0, v_ = 0.0, f_ = 0.0;
  std::uint32_t sequence_ = 0;
};

LoopOptions Lockstep(double duration_s) {
  LoopOptions lo;
  lo.clock = ClockSource::kLockstep;
  lo.rate_hz = 1.0 / kT;
  lo.duration_s = duration_s;
  lo.safety.instability.enabled = false;
  return lo;
}

TEST(ExcitationLaw, PlaysTheSignalPlusCentringAndClips) {
  ExcitationLawOptions o;
  o.centring_stiffness_N_per_m = 2.0;
  o.position_range_m = 0.1;
  o.max_force_N = 1.0;
  ExcitationLaw law({0.3, -0.2, 5.0}, o);
  EXPECT_DOUBLE_EQ(law.Update(0.01), 0.3);  // first sample is x_ref: no centring
  EXPECT_TRUE(law.has_reference());
  EXPECT_DOUBLE_EQ(law.reference_position_m(), 0.01);
  EXPECT_DOUBLE_EQ(law.Update(0.03), -0.2 - 2.0 * 0.02);   // spring back towards x_ref
  EXPECT_DOUBLE_EQ(law.Update(0.01), 1.0);                 // 5 N clipped to the limit
  EXPECT_EQ(law.clipped_samples(), 1u);
  // Past the end of the signal: centring only; beyond 0.7 R the soft wall (20 K_c).
  const double d = 0.09;
  EXPECT_NEAR(law.Update(0.01 + d), -2.0 * d - 40.0 * (d - 0.07), 1e-12);
  EXPECT_EQ(law.samples(), 4u);
  EXPECT_NEAR(law.peak_excursion_m(), d, 1e-15);
  EXPECT_FALSE(law.left_range());
}

// Breakaway cycles after the signal: a dwell at zero, then a ramp of r per
// sample in alternating directions that ends (zero) at the first sample the
// handle has moved breakaway_motion_m from where the ramp began, or at the
// peak; the ramp level at the end is remembered, a ramp at the peak counted.
TEST(ExcitationLaw, BreakawayCyclesDwellRampAndStopOnMotion) {
  ExcitationLawOptions o;
  o.centring_stiffness_N_per_m = 0.0;
  o.breakaway_cycles = 3;
  o.breakaway_start = 2;          // after a 2-sample signal
  o.breakaway_cycle_samples = 10;
  o.breakaway_dwell_samples = 3;
  o.breakaway_ramp_N_per_sample = 0.1;
  o.breakaway_peak_N = 0.45;
  o.breakaway_motion_m = 1e-3;
  ExcitationLaw law({0.7, 0.7}, o);
  std::vector<double> f;
  // Cycle 0 (samples 2..11): held until sample 2 + 3 + 3, then moved 1 mm.
  // Cycle 1 (12..21): never moves: the ramp ends at the peak 0.45 N.
  // Cycle 2 (22..31): moves 1 mm at its second ramp sample.
  for (int k = 0; k < 32; ++k) {
    double x = 0.0;
    if (k >= 8 && k < 12) x = 1e-3;
    if (k >= 12 && k < 22) x = 1e-3;  // rests where cycle 0 left it
    if (k >= 22) x = k >= 26 ? 0.0 : 1e-3;
    f.push_back(law.Update(x));
  }
  const std::vector<double> expected = {
      0.7, 0.7,                                     // the signal
      0, 0, 0, 0.0, 0.1, 0.2, 0, 0, 0, 0,           // dwell, ramp 0 .. 0.2, moved at 0.3
      0, 0, 0, -0.0, -0.1, -0.2, -0.3, -0.4, 0, 0,  // dwell, ramp to the peak, then zero
      0, 0, 0, 0.0, 0, 0, 0, 0, 0, 0};              // dwell, moved at its second sample
  ASSERT_EQ(f.size(), expected.size());
  for (std::size_t k = 0; k < f.size(); ++k) EXPECT_NEAR(f[k], expected[k], 1e-12) << "k = " << k;
  ASSERT_EQ(law.breakaway_forces_N().size(), 2u);
  EXPECT_NEAR(law.breakaway_forces_N()[0], 0.3, 1e-12);
  EXPECT_NEAR(law.breakaway_forces_N()[1], 0.1, 1e-12);
  EXPECT_EQ(law.breakaway_misses(), 1);
  // Reset starts over.
  law.Reset();
  EXPECT_TRUE(law.breakaway_forces_N().empty());
  EXPECT_EQ(law.breakaway_misses(), 0);
}

TEST(ExcitationLaw, BadBreakawayOptionsNameTheValue) {
  ExcitationLawOptions o;
  o.breakaway_cycles = 1;
  o.breakaway_cycle_samples = 5;
  o.breakaway_dwell_samples = 5;
  o.breakaway_ramp_N_per_sample = 0.1;
  o.breakaway_peak_N = 1.0;
  o.breakaway_motion_m = 1e-3;
  try {
    ExcitationLaw law({}, o);
    FAIL() << "a cycle no longer than its dwell was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "breakaway_cycle_samples = 5 must exceed breakaway_dwell_samples = 5");
  }
}

TEST(ExcitationLaw, LeavingTheRangeCommandsZeroAndStopsTheLoop) {
  test::ReferenceMassParameters p;
  p.c_N = 0.0;
  test::ReferenceMassDevice device(p);
  ExcitationLawOptions o;
  o.centring_stiffness_N_per_m = 0.0;
  o.position_range_m = 0.002;
  ExcitationLaw law(std::vector<double>(2000, 0.5), o);  // constant push: leaves in ~30 ms
  TempDir dir;
  const ExcitationLoopRun run =
      RunExcitationLoop(device, law, Lockstep(2.0), dir / "push.hrlog", {{"test", true}});
  ASSERT_TRUE(law.left_range());
  EXPECT_GT(std::abs(law.left_range_offset_m()), 0.002);
  EXPECT_EQ(run.loop.reason, StopReason::kStopRequested);
  EXPECT_TRUE(run.loop.force_zeroed);
  // The violating tick is the last one and commanded zero.
  ASSERT_FALSE(run.records.empty());
  EXPECT_LT(run.records.size(), 2000u);
  EXPECT_EQ(run.records.back().force_command_N, 0.0);
  EXPECT_EQ(run.records[run.records.size() - 2].force_command_N, 0.5);
  EXPECT_NEAR(law.left_range_time_s(), (run.records.size() - 1) * kT, 1e-12);
  // The log's summary says why.
  const nlohmann::json h = ReadLogHeader(dir / "push.hrlog");
  EXPECT_EQ(h["summary"]["reason"], "stop requested");
  EXPECT_EQ(h["summary"]["excitation_law"]["left_range"], true);
}

TEST(ActuatorNoiseDevice, NoiseOnlyOnExcitationWritesNeverOnTheSafetyStop) {
  ForceRecordingMass inner;
  ActuatorNoiseDevice noisy(inner, 0.005, 3);
  ExcitationLawOptions o;
  o.centring_stiffness_N_per_m = 0.0;
  std::vector<double> u(1000);
  for (std::size_t k = 0; k < u.size(); ++k) u[k] = k % 2 ? 0.2 : -0.2;  // stays put
  ExcitationLaw law(u, o);
  law.set_noise_device(&noisy);
  const ExcitationLoopRun run = RunExcitationLoop(noisy, law, Lockstep(1.0), "", {});
  ASSERT_EQ(run.records.size(), 1000u) << run.loop.message;
  ASSERT_EQ(inner.written.size(), 1001u);  // 1000 ticks + the final zero
  EXPECT_EQ(inner.written.back(), 0.0);    // the stop is exactly zero
  double sum = 0.0, sq = 0.0;
  for (std::size_t k = 0; k < 1000; ++k) {
    EXPECT_EQ(run.records[k].force_command_N, u[k]);  // the log has the clean command
    const double w = inner.written[k] - u[k];
    sum += w;
    sq += w * w;
  }
  const double mean = sum / 1000, sd = std::sqrt(sq / 1000 - mean * mean);
  EXPECT_NEAR(sd, 0.005, 0.0005);   // 1000 samples: σ known to ~2 %
  EXPECT_NEAR(mean, 0.0, 0.0006);   // 3.8 standard errors
  EXPECT_EQ(inner.state(), LifecycleState::kActive);
  noisy.Deactivate();
  EXPECT_EQ(inner.state(), LifecycleState::kInactive);
}

TEST(ExcitationLog, InMemoryRecordEqualsTheLogFile) {
  test::ReferenceMassParameters p;
  test::ReferenceMassDevice device(p);
  ExcitationOptions eo;
  eo.duration_s = 2.0;
  eo.taper_s = 0.2;
  ExcitationLawOptions o;
  ExcitationLaw law(ExcitationSignal(eo, kT), o);
  TempDir dir;
  const std::string path = dir / "trial.hrlog";
  nlohmann::json header = {{"device", {{"period_s", kT}, {"counts_per_m", 1.0 / p.delta_m}}},
                           {"excitation", {{"max_force_N", 0.0}}},
                           {"description", "reference mass"}};
  const ExcitationLoopRun run = RunExcitationLoop(device, law, Lockstep(2.0), path, header);
  EXPECT_EQ(run.log.records_written, 2000u);
  const std::vector<LogRecord> file = ReadLogRecords(path);
  ASSERT_EQ(file.size(), run.records.size());
  for (std::size_t i = 0; i < file.size(); ++i) {
    ASSERT_EQ(std::memcmp(&file[i], &run.records[i], sizeof(LogRecord)), 0) << "record " << i;
  }
  const IdentificationRecord a =
      LogRecordsToIdentificationRecord(run.records, kT, p.delta_m, 0.0, "reference mass");
  const IdentificationRecord b = IdentificationRecordFromLog(path);
  EXPECT_EQ(a.time_s, b.time_s);
  EXPECT_EQ(a.position_m, b.position_m);
  EXPECT_EQ(a.force_N, b.force_N);
  EXPECT_EQ(a.delta_m, b.delta_m);
  EXPECT_EQ(a.period_s, b.period_s);
  EXPECT_EQ(b.description, "reference mass");
  ASSERT_EQ(a.time_s.size(), 2000u);
  EXPECT_DOUBLE_EQ(a.time_s[1999], 1999 * kT);
}

TEST(ExcitationLog, CorruptedRecordIsRefused) {
  test::ReferenceMassParameters p;
  test::ReferenceMassDevice device(p);
  ExcitationLaw law(std::vector<double>(100, 0.1), ExcitationLawOptions{});
  TempDir dir;
  const std::string path = dir / "c.hrlog";
  RunExcitationLoop(device, law, Lockstep(0.1), path, {});
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(std::filesystem::file_size(path) - 96 * 10 + 40));
    const char junk = 0x5a;
    f.write(&junk, 1);
  }
  try {
    ReadLogRecords(path);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("record 90 fails its checksum"), std::string::npos)
        << e.what();
  }
  try {
    IdentificationRecordFromLog(path);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no number device.period_s"), std::string::npos)
        << e.what();
  }
}

// RunExcitation: the records it returns are read back from the per-trial
// logs, identical to a run without logs; rests are zero force, logged.
TEST(RunExcitationThroughLoop, LogsEveryTrialAndRestAndReadsTheRecordsBack) {
  test::ReferenceMassParameters p;
  ExcitationOptions o;
  o.trials = 2;
  o.duration_s = 1.5;
  o.taper_s = 0.2;
  o.rest_s = 0.25;
  o.breakaway_cycles = 0;  // the signal alone: 1500 samples
  o.force_noise_N = 0.005;
  TempDir dir;
  o.log_dir = (dir.path() / "logs").string();
  test::ReferenceMassDevice logged_device(p);
  const ExcitationRun logged = RunExcitation(logged_device, o);
  EXPECT_EQ(logged.clock, "lockstep");
  ASSERT_EQ(logged.log_paths.size(), 2u);
  EXPECT_EQ(logged.log_paths[0], o.log_dir + "/trial_01.hrlog");
  EXPECT_EQ(logged.log_paths[1], o.log_dir + "/trial_02.hrlog");
  ASSERT_EQ(logged.rest_log_paths.size(), 1u);
  EXPECT_EQ(logged.rest_log_paths[0], o.log_dir + "/rest_01.hrlog");

  o.log_dir.clear();
  test::ReferenceMassDevice memory_device(p);
  const ExcitationRun memory = RunExcitation(memory_device, o);
  ASSERT_EQ(memory.records.size(), 2u);
  EXPECT_TRUE(memory.log_paths[0].empty());
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(logged.records[i].position_m, memory.records[i].position_m) << "trial " << i;
    EXPECT_EQ(logged.records[i].force_N, memory.records[i].force_N) << "trial " << i;
    EXPECT_EQ(logged.records[i].time_s, memory.records[i].time_s) << "trial " << i;
    EXPECT_EQ(logged.records[i].description, memory.records[i].description);
    ASSERT_EQ(logged.records[i].time_s.size(), 1500u);
  }
  const nlohmann::json trial = ReadLogHeader(logged.log_paths[1]);
  EXPECT_EQ(trial["law"]["name"], "excitation");
  EXPECT_EQ(trial["trial"], 2);
  EXPECT_EQ(trial["summary"]["reason"], "completed");
  EXPECT_EQ(trial["summary"]["ticks"], 1500);
  const std::vector<LogRecord> rest = ReadLogRecords(logged.rest_log_paths[0]);
  ASSERT_EQ(rest.size(), 250u);
  for (const LogRecord& r : rest) EXPECT_EQ(r.force_command_N, 0.0);
  EXPECT_EQ(logged_device.state(), LifecycleState::kInactive);
}

TEST(RunExcitationThroughLoop, BadClockIsRefusedWithTheChoices) {
  ExcitationOptions o;
  o.clock = "wall";
  try {
    o.Validate();
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(
                  "clock must be \"auto\", \"host\", \"device\" or \"lockstep\", got \"wall\""),
              std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace hapticrig::sysid
