// The interlocks: saturation clips at the device limit, the brake replaces
// the law by damping above the speed limit, and the instability detector
// trips on a growing oscillation (but not on a steady limit cycle or a push)
// and, on the simulated Phantom, stops a spring beyond the stability limit.
#include "hapticrig/safety/safety_monitor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/logging/log_record.h"
#include "hapticrig/loop/realtime_loop.h"
#include "hapticrig/model/device_model.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

constexpr double kT = 0.001;

DeviceSample At(double x) {
  DeviceSample s;
  s.position_m = x;
  return s;
}

SafetyOptions Options(double max_force_N) {
  SafetyOptions o;
  o.period_s = kT;
  o.max_force_N = max_force_N;
  return o;
}

TEST(Safety, SaturationClipsAtTheDeviceLimitAndFlagsIt) {
  SafetyMonitor m(Options(2.0));
  std::uint32_t flags = 0;
  EXPECT_EQ(m.Filter(At(0.0), 5.0, &flags), 2.0);
  EXPECT_EQ(flags, kFlagSaturated);
  flags = 0;
  EXPECT_EQ(m.Filter(At(0.0), -3.0, &flags), -2.0);
  flags = 0;
  EXPECT_EQ(m.Filter(At(0.0), 1.5, &flags), 1.5);
  EXPECT_EQ(flags, 0u);
  EXPECT_EQ(m.saturated_ticks(), 2u);
}

TEST(Safety, VelocityBrakeReplacesTheLawAboveTheLimitAndReleasesBelow80Percent) {
  // x moves at 2 m/s: the filtered estimate passes the 1 m/s limit within a
  // few time constants of the 30 Hz filter; then F = -B_brake v̂ (5 Ns/m).
  SafetyMonitor m(Options(0.0));
  std::uint32_t flags = 0;
  double f = 0.0;
  int i = 0;
  for (; i < 200 && !(flags & kFlagVelocityBrake); ++i) {
    flags = 0;
    f = m.Filter(At(2.0 * kT * i), 0.7, &flags);
  }
  ASSERT_TRUE(flags & kFlagVelocityBrake);
  EXPECT_LT(i, 20);  // 1 - e^{-2π 30 t} > 1/2 after ~4 ms
  EXPECT_NEAR(f, -5.0 * m.velocity_estimate_m_s(), 1e-12);
  EXPECT_GT(m.velocity_estimate_m_s(), 1.0);
  // Stop moving: the estimate decays; the law's force returns below 0.8 m/s.
  const double x_stop = 2.0 * kT * (i - 1);
  for (int j = 0; j < 200; ++j) {
    flags = 0;
    f = m.Filter(At(x_stop), 0.7, &flags);
  }
  EXPECT_EQ(flags, 0u);
  EXPECT_EQ(f, 0.7);
}

TEST(Safety, GrowingOscillationTripsWithAMessageAndZeroForceForGood) {
  // F = 0.5 e^{σ t} sin(2π 40 t), σ = 5 /s: amplitude x1.65 per 100 ms window,
  // so the 5th consecutive growing window after the first (t = 0.6 s) trips.
  SafetyMonitor m(Options(0.0));
  int tripped_at = -1;
  for (int i = 0; i < 2000; ++i) {
    const double t = i * kT;
    std::uint32_t flags = 0;
    const double f = m.Filter(At(0.0), 0.5 * std::exp(5 * t) * std::sin(2 * M_PI * 40 * t), &flags);
    if (m.tripped()) {
      EXPECT_EQ(f, 0.0);
      EXPECT_EQ(flags & kFlagInstability, kFlagInstability);
      if (tripped_at < 0) tripped_at = i;
    }
  }
  ASSERT_GT(tripped_at, 0);
  EXPECT_NEAR(tripped_at * kT, 0.6, 0.01);
  const std::string msg = m.trip_message();
  EXPECT_EQ(msg.rfind("instability detector: force oscillation grew ", 0), 0u) << msg;
  EXPECT_NE(msg.find("over 5 windows of 100 ms"), std::string::npos) << msg;
  EXPECT_NE(msg.find("force set to zero"), std::string::npos) << msg;
}

TEST(Safety, SteadyLimitCycleAndASteadyPushDoNotTrip) {
  // A quantization limit cycle keeps its amplitude; a user pushing into the
  // wall ramps the force without oscillating. Neither is an instability.
  SafetyMonitor cycle(Options(0.0)), push(Options(0.0));
  for (int i = 0; i < 10000; ++i) {
    const double t = i * kT;
    std::uint32_t flags = 0;
    cycle.Filter(At(0.0), 0.3 * std::sin(2 * M_PI * 25 * t), &flags);
    push.Filter(At(0.0), 2.0 * t + 0.01 * std::sin(2 * M_PI * 30 * t), &flags);
  }
  EXPECT_FALSE(cycle.tripped()) << cycle.trip_message();
  EXPECT_FALSE(push.tripped()) << push.trip_message();
}

TEST(Safety, OscillationHiddenBySaturationTrips) {
  SafetyMonitor m(Options(1.0));
  int i = 0;
  for (; i < 1000 && !m.tripped(); ++i) {
    std::uint32_t flags = 0;
    m.Filter(At(0.0), 3.0 * std::sin(2 * M_PI * 20 * i * kT), &flags);
  }
  EXPECT_TRUE(m.tripped());
  EXPECT_EQ(i, 200);  // two 100 ms windows; 20 Hz sampled at 1 kHz peaks at 2.99 N
  EXPECT_EQ(std::string(m.trip_message()),
            "instability detector: the law asked for more than the 1 N force limit in both "
            "directions for 2 windows of 100 ms (amplitude 2.99 N); force set to zero");
}

TEST(Safety, BadOptionsNameTheField) {
  SafetyOptions o = Options(0.0);
  o.instability.growth_ratio = 0.9;
  try {
    SafetyMonitor m(o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "instability growth_ratio must be > 1, got 0.9");
  }
}

DeviceModel Phantom() {
  return DeviceModel::Load(std::string(HAPTICRIG_SOURCE_DIR) + "/calibration/phantom/model.json");
}

// K_max = 1110.6 N/m for the Phantom model with B = 0.5 Ns/m, f0 = 100 Hz,
// n = 2 (hapticrig.analysis.uncoupled_k_max; the paper's Eq. 22 boundary).
constexpr double kKmax = 1110.6;

LoopSummary RunSpring(double K, double x0_m) {
  // Without Coulomb friction: friction adds amplitude-dependent damping that
  // the linear boundary does not include (at 2 mm, 1.3 K_max decays with c).
  SimDeviceOptions so;
  so.x0_m = x0_m;
  DeviceModel model = Phantom();
  model.c_N = 0.0;
  SimDevice dev(model, so);
  SpringDamperParameters p;
  p.K_N_per_m = K;
  p.B_Ns_per_m = 0.5;
  p.f0_Hz = 100.0;
  p.n = 2;
  SpringDamperLaw law(p);
  LoopOptions o;
  o.clock = ClockSource::kLockstep;
  o.duration_s = 10.0;
  o.safety.velocity_limit_m_s = 0.0;  // let the oscillation show itself
  RealtimeLoop loop(dev, law, o);
  LoopSummary s = loop.Run();
  EXPECT_EQ(dev.plant().command_N(), 0.0) << "force not zero at the end";
  return s;
}

TEST(Safety, SpringBeyondTheStabilityLimitIsStoppedOnTheSimulatedPhantom) {
  const LoopSummary unstable = RunSpring(1.3 * kKmax, 0.002);
  EXPECT_EQ(unstable.reason, StopReason::kInstability) << unstable.message;
  EXPECT_LT(unstable.ticks, 10000u);
  EXPECT_EQ(unstable.message.rfind("instability detector: ", 0), 0u);
  EXPECT_TRUE(unstable.force_zeroed);
  const LoopSummary stable = RunSpring(0.7 * kKmax, 0.002);
  EXPECT_EQ(stable.reason, StopReason::kCompleted) << stable.message;
}

TEST(Safety, PositionStepIsJudgedOverTheTimeItTook) {
  // A 3 cm step is 30 m/s between consecutive 1 ms reports: above the
  // plausible 20 m/s, a sample fault. The same step after 99 lost or drained
  // reports (device sequence +100) took 100 ms: 0.3 m/s, a moving hand, and
  // the brake's velocity estimate sees 0.3 m/s, not 30 m/s. (These samples
  // carry no device time, so the sequence alone gives the span.)
  auto at = [](double x, std::uint32_t sequence, std::int64_t device_time_us = 0) {
    DeviceSample s = At(x);
    s.sequence = sequence;
    s.device_time_us = device_time_us;
    return s;
  };
  std::uint32_t flags = 0;
  SafetyMonitor consecutive(Options(0.0));
  consecutive.Filter(at(0.0, 7), 0.0, &flags);
  EXPECT_EQ(consecutive.Filter(at(0.03, 8), 1.0, &flags), 0.0);
  EXPECT_TRUE(consecutive.sample_fault());
  EXPECT_TRUE(flags & kFlagReadError);
  EXPECT_NE(std::string(consecutive.trip_message()).find("0.03 m in 1 ms (1 period of 1 ms;"),
            std::string::npos)
      << consecutive.trip_message();

  flags = 0;
  SafetyMonitor gap(Options(0.0));
  gap.Filter(at(0.0, 7), 0.0, &flags);
  EXPECT_EQ(gap.Filter(at(0.03, 107), 1.0, &flags), 1.0);
  EXPECT_FALSE(gap.tripped());
  EXPECT_EQ(flags, 0u);
  const double alpha = std::exp(-2.0 * M_PI * 30.0 * kT);  // the 30 Hz estimate filter
  EXPECT_NEAR(gap.velocity_estimate_m_s(), (1.0 - alpha) * 0.3, 1e-12);

  // Over the gap 20 m/s is still the limit: 3 m in 100 ms is 30 m/s.
  SafetyMonitor far(Options(0.0));
  far.Filter(at(0.0, 7), 0.0, &flags);
  far.Filter(at(3.0, 107), 1.0, &flags);
  EXPECT_TRUE(far.sample_fault());
  EXPECT_NE(std::string(far.trip_message()).find("in 100 ms (100 periods of 1 ms;"),
            std::string::npos)
      << far.trip_message();

  // With device times the span is their difference, at least T and at most
  // what the sequence says: 100 reports in 100 ms pass; a sequence that
  // jumps by 100 while the device clock moves 1 ms (a device reporting
  // faster than the loop, or a bad sequence) is judged over 1 ms.
  SafetyMonitor timed(Options(0.0));
  timed.Filter(at(0.0, 7, 5000), 0.0, &flags);
  timed.Filter(at(0.03, 107, 105000), 1.0, &flags);
  EXPECT_FALSE(timed.tripped());
  SafetyMonitor fast(Options(0.0));
  fast.Filter(at(0.0, 7, 5000), 0.0, &flags);
  fast.Filter(at(0.03, 107, 6000), 1.0, &flags);
  EXPECT_TRUE(fast.sample_fault());
  EXPECT_NE(std::string(fast.trip_message()).find("in 1 ms (1 period of 1 ms;"),
            std::string::npos)
      << fast.trip_message();
}

}  // namespace
}  // namespace hapticrig
