// The structured fit's segment model (structured_model.h): its exact ZOH of
// the linear state against closed forms and against the simulated plant.
#include "hapticrig/sysid/structured_model.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <vector>

#include <ceres/jet.h>

#include "hapticrig/model/device_model.h"
#include "hapticrig/plant/plant.h"
#include "hapticrig/sysid/structure.h"

namespace hapticrig::sysid {
namespace {

// expm of an undamped oscillator's matrix [[0, 1], [-w², 0]] t is the
// rotation [[cos wt, sin wt / w], [-w sin wt, cos wt]], here with wt = 40
// (many squarings) to 1e-12.
TEST(StructuredModel, ExpmOfAnOscillatorIsItsRotation) {
  const double w = 2.0 * M_PI * 80.0, t = 40.0 / w;
  Eigen::Matrix2d a;
  a << 0.0, t, -w * w * t, 0.0;
  const Eigen::Matrix2d e = ExpmTaylor<double, 2>(a);
  EXPECT_NEAR(e(0, 0), std::cos(w * t), 1e-12);
  EXPECT_NEAR(e(0, 1) * w, std::sin(w * t), 1e-12);
  EXPECT_NEAR(e(1, 0) / w, -std::sin(w * t), 1e-12);
  EXPECT_NEAR(e(1, 1), std::cos(w * t), 1e-12);
}

// Without friction the structured model is linear and its ZOH map exact, so
// the motor-side position of a two-mass device with a mode (80 Hz, ζ 0.05,
// r 0.3) and an amplifier lag (150 Hz) driven by a held force follows the
// simulated plant (its own exact ZOH) to rounding: 1e-10 m (1e-7 of the
// travel) over 2 s.
TEST(StructuredModel, FrictionlessModeAndLagMatchTheSimulatedPlant) {
  DeviceModel dm;
  dm.m_kg = 0.094;
  dm.b_Ns_per_m = 0.1;
  dm.c_N = 0.0;
  dm.delta_m = 0.0;
  dm.T_s = 0.001;
  dm.elements.mode_f_hz = 80.0;
  dm.elements.mode_zeta = 0.05;
  dm.elements.mode_mass_ratio = 0.3;
  dm.elements.amp_bw_hz = 150.0;
  Plant plant(PlantParameters::FromModel(dm));
  const int n = 2000;
  std::vector<double> force(n + 2), x_plant(n);
  for (int k = 0; k < n + 2; ++k) force[k] = 0.5 * std::sin(2.0 * M_PI * (2.0 + 0.05 * k) * k * 1e-3);
  force[0] = 0.0;  // the segment starts at k0 = 1 with F_a = force[0]
  plant.SetCommand(force[0]);
  plant.Advance();
  for (int i = 0; i < n; ++i) {
    x_plant[i] = plant.position_m();
    plant.SetCommand(force[1 + i]);
    plant.Advance();
  }
  StructuredSetup s;
  s.structure.mode = true;
  s.structure.amp_lag = true;
  s.substeps = 2;
  s.period_s = 0.001;
  s.epsilon_m_s = 1e-3;
  const double theta[3] = {0.094, 0.1, 0.0};
  const double el[5] = {80.0, 0.05, 0.3, 150.0, 0.0};
  // Start from the plant's state after one sample (x1, v1, d, d', F_a).
  DeviceModel rest = dm;
  Plant p0(PlantParameters::FromModel(rest));
  p0.SetCommand(0.0);
  p0.Advance();
  const double state[5] = {p0.position_m(), p0.velocity_m_s(),
                           p0.handle_position_m() - p0.position_m(),
                           p0.handle_velocity_m_s() - p0.velocity_m_s(), p0.actuator_force_N()};
  std::vector<double> x(n);
  SimulateStructuredSegment<double>(theta, el, state, force.data(), 1, n, s, x.data());
  double worst = 0.0, peak = 0.0;
  for (int i = 0; i < n; ++i) {
    worst = std::max(worst, std::abs(x[i] - x_plant[i]));
    peak = std::max(peak, std::abs(x_plant[i]));
  }
  EXPECT_GT(peak, 1e-3);  // it moved
  EXPECT_LT(worst, 1e-10) << "largest difference " << worst << " m";
}

// The cached ZOH maps are the uncached ones, for doubles and for Jets.
TEST(StructuredModel, CachedMapsEqualFreshOnes) {
  StructuredSetup s;
  s.structure.mode = true;
  s.period_s = 0.001;
  s.epsilon_m_s = 1e-3;
  s.cache = std::make_shared<ZohCache>();
  using J = ZohCache::Jet;
  J theta[3] = {J(0.094, 0), J(0.1, 1), J(0.11, 2)};
  J el[5] = {J(80.0, 3), J(0.05, 4), J(0.3, 5), J(0.0, 6), J(0.0, 7)};
  const ZohMaps<J> a = CachedZohMaps(theta, el, s);
  const ZohMaps<J> b = CachedZohMaps(theta, el, s);  // from the cache
  StructuredSetup fresh = s;
  fresh.cache = nullptr;
  const ZohMaps<J> c = CachedZohMaps(theta, el, fresh);
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j) {
      EXPECT_EQ(b.phi(i, j).a, c.phi(i, j).a);
      EXPECT_EQ(a.phi(i, j).v, c.phi(i, j).v);
    }
  el[0] = J(90.0, 3);  // a new value is recomputed, not served stale
  const ZohMaps<J> d = CachedZohMaps(theta, el, s);
  EXPECT_NE(d.phi(3, 2).a, a.phi(3, 2).a);
}

TEST(ModelStructure, NamesRoundTripAndBadElementsAreNamed) {
  EXPECT_EQ(ModelStructure::FromString("mode+amp_lag").Name(), "amp_lag+mode");
  EXPECT_TRUE(ModelStructure::FromString("rigid").rigid());
  EXPECT_EQ(ModelStructure::FromString("stiction").num_element_parameters(), 1);
  try {
    ModelStructure::FromString("mode+modes");
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("unknown plant element \"modes\""), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("amp_lag, mode, stiction"), std::string::npos);
  }
}

}  // namespace
}  // namespace hapticrig::sysid
