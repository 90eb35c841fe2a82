// Lockstep running of LoopCore on the simulated device (cpp/src/loop/lockstep.cc).
#include "hapticrig/loop/lockstep.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "hapticrig/control/spring_damper_law.h"
#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

DeviceModel Model() {
  DeviceModel m;
  m.m_kg = 0.094;
  m.b_Ns_per_m = 0.1;
  m.c_N = 0.0;
  m.delta_m = 0.0;
  m.T_s = 1e-3;
  m.name = "test";
  return m;
}

TEST(Lockstep, RecordsTheSampledLoopOfFig2a) {
  // Tick i reads x(iT); with the spring law the force written is -K x̂_i and
  // acts over the next sample (ZOH), exactly as the plant driven by hand.
  SimDeviceOptions o;
  o.v0_m_s = 0.1;
  SimDevice dev(Model(), o);
  dev.Configure();
  dev.Activate();
  SpringDamperParameters p;
  p.K_N_per_m = 200;
  SpringDamperLaw law(p);
  LockstepRecord rec;
  LockstepOptions opt;
  opt.num_ticks = 500;
  const auto s = RunLockstep(dev, law, opt, &rec);
  ASSERT_TRUE(s.ok) << s.message;
  EXPECT_EQ(s.BriefReport(), "lockstep: 500 ticks ok");
  ASSERT_EQ(rec.size(), 500u);

  PlantParameters pp = PlantParameters::FromModel(Model());
  pp.v0_m_s = 0.1;
  Plant ref(pp);
  for (std::size_t i = 0; i < 500; ++i) {
    if (i) ref.Advance();
    EXPECT_EQ(rec.t_s[i], ref.time_s());
    EXPECT_EQ(rec.x_m[i], ref.position_m());
    EXPECT_EQ(rec.x_hat_m[i], ref.position_m());  // Δ = 0
    EXPECT_EQ(rec.F_a_N[i], -200 * ref.position_m());
    EXPECT_EQ(rec.F_h_N[i], 0.0);
    ref.SetCommand(-200 * ref.position_m());
  }
}

class NanLaw final : public ControlLaw {
 public:
  double Update(double x) noexcept override {
    return ++n_ == 7 ? std::numeric_limits<double>::quiet_NaN() : -x;
  }
  void Reset() noexcept override { n_ = 0; }

 private:
  int n_ = 0;
};

TEST(Lockstep, NonFiniteForceFromAUserLawStopsWithAClearMessage) {
  SimDevice dev(Model());
  dev.Configure();
  dev.Activate();
  NanLaw law;
  LockstepRecord rec;
  LockstepOptions opt;
  opt.num_ticks = 100;
  const auto s = RunLockstep(dev, law, opt, &rec);
  EXPECT_FALSE(s.ok);
  EXPECT_EQ(s.status, IoStatus::kInvalidCommand);
  EXPECT_EQ(s.ticks_run, 7u);
  EXPECT_EQ(rec.size(), 7u);
  EXPECT_EQ(s.message,
            "tick 6 (t = 0.006 s): the control law returned a non-finite force (nan N) for "
            "x_hat = 0 m; the device was sent zero force");
  EXPECT_EQ(dev.plant().command_N(), 0.0);
}

TEST(Lockstep, RefusesADeviceThatIsNotActive) {
  SimDevice dev(Model());
  NanLaw law;
  LockstepRecord rec;
  try {
    RunLockstep(dev, law, LockstepOptions{}, &rec);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "RunLockstep: the device must be active, it is unconfigured "
                           "(call Configure() and Activate() first)");
  }
}

}  // namespace
}  // namespace hapticrig
