// The loop enforces the gains envelope without Python: it refuses to start
// (before the device is activated, so before any force) on gains outside the
// envelope, another device's serial, another model, or a malformed file; only
// `unsafe` runs anyway, and says so in the log header; a gain change during
// the run outside the envelope is refused and the last allowed gains stay.
#include "hapticrig/safety/gain_guard.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/logging/log_writer.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

std::string Source(const std::string& rel) { return std::string(HAPTICRIG_SOURCE_DIR) + "/" + rel; }

// The Python-written seed envelope for the paper's example device: region 0 is
// n = 1, f0 in [50, 100] Hz, B in [0, 5] Ns/m, K up to 114.42 N/m.
nlohmann::json Example() {
  std::ifstream in(Source("tests/fuzz/envelope/corpus/example-gains.json"));
  return nlohmann::json::parse(in);
}
constexpr double kLimit = 114.42156387017587;

std::string WriteTemp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name + "_" + std::to_string(::getpid());
  std::ofstream(path) << text;
  return path;
}

DeviceModel ExampleModel() { return DeviceModel::Load(Source("calibration/example/model.json")); }

SpringDamperLaw Spring(double K) {
  SpringDamperParameters p;
  p.K_N_per_m = K;
  p.B_Ns_per_m = 0.0;
  p.f0_Hz = 75.0;
  p.n = 1;
  p.T_s = 0.001;
  return SpringDamperLaw(p);
}

LoopOptions Lockstep(const std::string& envelope, double duration_s = 0.3) {
  LoopOptions o;
  o.clock = ClockSource::kLockstep;
  o.rate_hz = 1000.0;
  o.duration_s = duration_s;
  o.realtime.print_warnings = false;
  o.gains.envelope_path = envelope;
  return o;
}

SimDeviceOptions Displaced() {
  SimDeviceOptions so;
  so.x0_m = 0.002;  // the spring has something to push against
  return so;
}

// Runs and returns the refusal, or "(ran)"; the device must not have been activated.
std::string RefusalOf(SimDevice& dev, ControlLaw& law, const LoopOptions& o) {
  const bool was_active = dev.state() == LifecycleState::kActive;  // by an earlier run
  try {
    RealtimeLoop loop(dev, law, o);
    loop.Run();
  } catch (const GainsRefused& e) {
    EXPECT_TRUE(was_active || dev.state() != LifecycleState::kActive)
        << "refused after the device was activated";
    return e.what();
  }
  return "(ran)";
}

TEST(GainGuard, RunsGainsInsideTheEnvelope) {
  const std::string env = WriteTemp("inside.json", Example().dump());
  SimDevice dev(ExampleModel(), Displaced());
  SpringDamperLaw law = Spring(100.0);
  RealtimeLoop loop(dev, law, Lockstep(env));
  const LoopSummary s = loop.Run();
  EXPECT_EQ(s.reason, StopReason::kCompleted);
  EXPECT_EQ(s.ticks, 300u);
  EXPECT_TRUE(s.gains["check"]["inside"].get<bool>());
  EXPECT_EQ(s.gains["check"]["region"], "n1-f0_50-100-B_0-5");
  std::remove(env.c_str());
}

TEST(GainGuard, RefusesGainsOutsideTheEnvelopeNamingTheLimit) {
  const std::string env = WriteTemp("outside.json", Example().dump());
  SimDevice dev(ExampleModel(), Displaced());
  SpringDamperLaw law = Spring(150.0);
  const std::string why = RefusalOf(dev, law, Lockstep(env));
  EXPECT_NE(why.find("gains refused by " + env + ": K = 150 N/m exceeds the envelope's limit "
                     "114.422 N/m for region 'n1-f0_50-100-B_0-5'"),
            std::string::npos)
      << why;
  EXPECT_NE(why.find("(pass --unsafe to run anyway)"), std::string::npos);
  // n outside every region is named too.
  SpringDamperParameters p = law.parameters();
  p.K_N_per_m = 50.0;
  p.n = 2;
  SpringDamperLaw n2(p);
  EXPECT_NE(RefusalOf(dev, n2, Lockstep(env)).find("n = 2 is outside the envelope"),
            std::string::npos);
  std::remove(env.c_str());
}

TEST(GainGuard, RefusesAnotherDevicesSerial) {
  nlohmann::json j = Example();
  j["device_serial"] = "SN-OTHER";  // the binding is not part of the model hash
  const std::string env = WriteTemp("serial.json", j.dump());
  SimDevice dev(ExampleModel(), Displaced());
  SpringDamperLaw law = Spring(100.0);
  const std::string why = RefusalOf(dev, law, Lockstep(env));
  EXPECT_NE(why.find("the envelope is for the device with serial 'SN-OTHER', not the connected "
                     "device sim://example (serial '" + dev.Info().serial + "')"),
            std::string::npos)
      << why;
  // The device's own serial binds.
  j["device_serial"] = dev.Info().serial;
  const std::string own = WriteTemp("own-serial.json", j.dump());
  EXPECT_EQ(RefusalOf(dev, law, Lockstep(own)), "(ran)");
  std::remove(env.c_str());
  std::remove(own.c_str());
}

TEST(GainGuard, RefusesAnotherModelsHash) {
  // The user says the run is for the phantom's model; the envelope is the example's.
  const std::string env = WriteTemp("model.json", Example().dump());
  SimDevice dev(ExampleModel(), Displaced());
  SpringDamperLaw law = Spring(100.0);
  LoopOptions o = Lockstep(env);
  o.gains.model_file = Source("calibration/phantom/model.json");
  const std::string why = RefusalOf(dev, law, o);
  EXPECT_NE(why.find("the envelope is for device model 'example' (sha256:647335dd9dc2), not the "
                     "device's model 'phantom'"),
            std::string::npos)
      << why;
  EXPECT_NE(why.find("m_kg 0.25 vs"), std::string::npos) << why;
  o.gains.model_file = Source("calibration/example/model.json");
  EXPECT_EQ(RefusalOf(dev, law, o), "(ran)");
  // An envelope that recorded its model file refuses a file with other bytes.
  nlohmann::json j = Example();
  j["model_file"] = {{"path", "calibration/example/model.json"},
                     {"hash", FileSha256(Source("calibration/example/model.json"))}};
  const std::string bound = WriteTemp("model-file.json", j.dump());
  const std::string copy = WriteTemp("model-copy.json", ExampleModel().ToJson().dump(1));
  o = Lockstep(bound);
  o.gains.model_file = copy;
  EXPECT_NE(RefusalOf(dev, law, o).find("is another file or was re-identified"), std::string::npos);
  for (const std::string& f : {env, bound, copy}) std::remove(f.c_str());
}

TEST(GainGuard, RefusesAMalformedFileBeforeTheLoopExists) {
  SimDevice dev(ExampleModel(), Displaced());
  SpringDamperLaw law = Spring(100.0);
  nlohmann::json j = Example();
  j["device_model"]["m_kg"] = 0.5;  // edited by hand: the hash no longer matches
  const std::string edited = WriteTemp("edited.json", j.dump());
  const std::string broken = WriteTemp("broken.json", "{\"schema\": ");
  for (const auto& [path, expect] :
       {std::pair<std::string, std::string>{edited, "does not match its device_model"},
        {broken, "not valid JSON"},
        {"/nonexistent/gains.json", "cannot read the envelope file"}}) {
    LoopOptions o = Lockstep(path);
    o.gains.unsafe = true;  // unsafe does not get past a file that cannot be read
    try {
      RealtimeLoop loop(dev, law, o);
      ADD_FAILURE() << "accepted " << path;
    } catch (const EnvelopeError& e) {
      EXPECT_NE(std::string(e.what()).find(expect), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).find(path), 0u) << e.what();
    }
  }
  EXPECT_EQ(dev.state(), LifecycleState::kUnconfigured);
  std::remove(edited.c_str());
  std::remove(broken.c_str());
}

TEST(GainGuard, RefusesAGainChangeOutsideTheEnvelopeAndKeepsTheLastAllowedGains) {
  // K = 100 N/m; at 0.1 s the schedule asks 200 N/m (above the 114.42 N/m
  // limit: refused, 100 stays); at 0.2 s 60 N/m (applied). With B = 0 the
  // law's force is exactly -K x_hat, so every record shows which K was in force.
  const std::string env = WriteTemp("schedule.json", Example().dump());
  SimDevice dev(ExampleModel(), Displaced());
  SpringDamperLaw law = Spring(100.0);
  LoopOptions o = Lockstep(env);
  o.gains.schedule = {GainStep{0.1, {200.0, 0.0, 75.0, 1}, 0.0},
                      GainStep{0.2, {60.0, 0.0, 75.0, 1}, 0.0}};
  std::vector<LogRecord> records;
  records.reserve(400);
  RealtimeLoop loop(dev, law, o);
  loop.set_record_buffer(&records);
  const LoopSummary s = loop.Run();
  ASSERT_EQ(s.reason, StopReason::kCompleted);
  ASSERT_EQ(records.size(), 300u);
  EXPECT_EQ(s.gain_changes_refused, 1u);
  EXPECT_EQ(s.gain_changes_applied, 1u);
  int nonzero = 0;
  for (const LogRecord& r : records) {
    const double K = r.tick < 200 ? 100.0 : 60.0;
    EXPECT_EQ(r.force_law_N, 0.0 - K * r.x_hat_m) << "tick " << r.tick;
    nonzero += r.x_hat_m != 0.0;
    EXPECT_EQ((r.flags & kFlagGainRefused) != 0, r.tick == 100) << "tick " << r.tick;
    EXPECT_EQ((r.flags & kFlagGainChanged) != 0, r.tick == 200) << "tick " << r.tick;
  }
  EXPECT_GT(nonzero, 250);
  const nlohmann::json& events = s.gains["events"];
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0]["tick"], 100);
  EXPECT_FALSE(events[0]["applied"].get<bool>());
  EXPECT_NE(events[0]["message"].get<std::string>().find(
                "refused, the last allowed gains stay: K = 200 N/m exceeds the envelope's limit"),
            std::string::npos);
  EXPECT_TRUE(events[1]["applied"].get<bool>());
  EXPECT_EQ(s.gains["final_gains"]["K_N_per_m"], 60.0);
  EXPECT_NE(s.Report().find("changes applied 1, refused 1"), std::string::npos);
  std::remove(env.c_str());
}

TEST(GainGuard, ARampStopsAtTheEnvelopesLimit) {
  // K ramps from 80 to 160 N/m over 0.1 s (one change per tick): the ticks up
  // to the 114.42 N/m limit apply, every one above it is refused, and the
  // gains in force never exceed the limit.
  const std::string env = WriteTemp("ramp.json", Example().dump());
  SimDevice dev(ExampleModel(), Displaced());
  SpringDamperLaw law = Spring(80.0);
  LoopOptions o = Lockstep(env);
  o.gains.schedule = {GainStep{0.05, {160.0, 0.0, 75.0, 1}, 0.1}};
  std::vector<LogRecord> records;
  records.reserve(400);
  RealtimeLoop loop(dev, law, o);
  loop.set_record_buffer(&records);
  const LoopSummary s = loop.Run();
  ASSERT_EQ(s.reason, StopReason::kCompleted);
  // K_j = 80 + 80 j / 100 <= 114.42 for j <= 43.
  EXPECT_EQ(s.gain_changes_applied, 43u);
  EXPECT_EQ(s.gain_changes_refused, 57u);
  EXPECT_LE(s.gains["final_gains"]["K_N_per_m"].get<double>(), kLimit);
  EXPECT_DOUBLE_EQ(s.gains["final_gains"]["K_N_per_m"].get<double>(), 80.0 + 80.0 * 43 / 100);
  for (const LogRecord& r : records) {
    if (r.x_hat_m != 0.0) {
      EXPECT_LE(-r.force_law_N / r.x_hat_m, kLimit * (1 + 1e-12));
    }
  }
  std::remove(env.c_str());
}

TEST(GainGuard, UnsafeRunsOutsideAndSaysSoInTheLogHeader) {
  const std::string env = WriteTemp("unsafe.json", Example().dump());
  const std::string log_path = WriteTemp("unsafe.hrlog", "");
  SimDevice dev(ExampleModel(), Displaced());
  SpringDamperLaw law = Spring(150.0);
  LoopOptions o = Lockstep(env);
  o.gains.unsafe = true;
  o.gains.schedule = {GainStep{0.25, {200.0, 0.0, 75.0, 1}, 0.0}};
  RealtimeLoop loop(dev, law, o);
  const nlohmann::json admitted = loop.Admit();  // before the log: its header records the check
  LogWriter log(log_path, {{"gains", admitted}});
  loop.set_log(&log);
  const LoopSummary s = loop.Run();
  log.Close(s.ToJson());
  EXPECT_EQ(s.reason, StopReason::kCompleted);
  EXPECT_EQ(s.gain_changes_applied, 1u);  // applied outside, as asked
  ASSERT_FALSE(s.warnings.empty());
  EXPECT_NE(s.warnings[0].find("--unsafe: running outside the envelope: K = 150 N/m exceeds"),
            std::string::npos);
  const nlohmann::json header = ReadLogHeader(log_path);
  EXPECT_TRUE(header["gains"]["unsafe"].get<bool>());
  EXPECT_FALSE(header["gains"]["check"]["inside"].get<bool>());
  EXPECT_NE(header["gains"]["check"]["violations"][0].get<std::string>().find("K = 150 N/m"),
            std::string::npos);
  const nlohmann::json& ev = header["summary"]["gains"]["events"][0];
  EXPECT_TRUE(ev["applied"].get<bool>());
  EXPECT_FALSE(ev["inside"].get<bool>());
  EXPECT_NE(ev["message"].get<std::string>().find("applied outside the envelope (unsafe)"),
            std::string::npos);
  std::remove(env.c_str());
  std::remove(log_path.c_str());
}

TEST(GainGuard, ScheduleFromJsonKeepsMissingGainsAndNamesBadFields) {
  const SpringDamperGains start{100.0, 1.0, 75.0, 1};
  const auto steps = ParseGainSchedule(
      nlohmann::json::parse(R"({"steps": [{"t_s": 0.5, "K_N_per_m": 50}, {"t_s": 1, "n": 2,
                             "ramp_s": 0.2}]})"),
      "sched.json", start);
  ASSERT_EQ(steps.size(), 2u);
  EXPECT_EQ(steps[0].gains.K_N_per_m, 50.0);
  EXPECT_EQ(steps[0].gains.B_Ns_per_m, 1.0);
  EXPECT_EQ(steps[1].gains.K_N_per_m, 50.0);
  EXPECT_EQ(steps[1].gains.n, 2);
  EXPECT_EQ(steps[1].ramp_s, 0.2);
  auto refusal = [&](const char* text) {
    try {
      ParseGainSchedule(nlohmann::json::parse(text), "sched.json", start);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_EQ(refusal(R"([{"t_s": 0.1, "K": 5}])"),
            "sched.json: step 0: unknown field 'K'; a step has t_s [s], K_N_per_m, B_Ns_per_m, "
            "f0_Hz, n, ramp_s [s]");
  EXPECT_EQ(refusal(R"([{"K_N_per_m": 5}])"),
            "sched.json: step 0: missing 't_s' (when the step starts [s])");
  EXPECT_NE(refusal(R"([{"t_s": 0.5, "ramp_s": 1}, {"t_s": 1.0}])")
                .find("starts before the previous step ends"),
            std::string::npos);
  EXPECT_NE(refusal(R"([{"t_s": 0.5, "n": 17}])").find("'n' must be an integer filter order"),
            std::string::npos);
}

}  // namespace
}  // namespace hapticrig
