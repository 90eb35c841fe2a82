// sim:// keys of the plant elements (cpp/src/transport/sim_device.cc): they
// reach the plant, override the model file, and bad values are refused
// naming the URI, the key and the fix.
#include <string>

#include <gtest/gtest.h>

#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

const std::string kCalibration = std::string(HAPTICRIG_SOURCE_DIR) + "/calibration";

TEST(SimElementKeys, KeysReachThePlant) {
  auto dev = OpenSimDevice(
      DeviceUri::Parse("sim://phantom?mode_f_hz=90&mode_zeta=0.05&mode_mass_ratio=0.3&"
                       "amp_bw_hz=300&c_static=0.2&enc_jitter_counts=0.4&seed=11"),
      kCalibration);
  const auto& el = dev->plant().parameters().elements;
  EXPECT_EQ(el.mode_f_hz, 90.0);
  EXPECT_EQ(el.mode_zeta, 0.05);
  EXPECT_EQ(el.mode_mass_ratio, 0.3);
  EXPECT_EQ(el.amp_bw_hz, 300.0);
  EXPECT_EQ(el.breakaway_N(0.11), 0.2);
  EXPECT_EQ(el.enc_jitter_counts, 0.4);
  EXPECT_EQ(dev->plant().parameters().seed, 11u);
  EXPECT_TRUE(dev->plant().general_path());
  EXPECT_EQ(dev->model().elements.mode_f_hz, 90.0);  // Info/logs carry the simulated model
  // Without keys the shipped Phantom stays rigid, on the closed-form path.
  auto rigid = OpenSimDevice(DeviceUri::Parse("sim://phantom"), kCalibration);
  EXPECT_FALSE(rigid->plant().general_path());
  EXPECT_FALSE(rigid->model().elements.any());
}

TEST(SimElementKeys, StictionHoldsThroughTheDeviceInterface) {
  // F_ext = 0.15 N between c = 0.11 N and c_static = 0.2 N: the device reads
  // the same count for 2000 samples; with c_static absent it slides away.
  for (const bool stiction : {true, false}) {
    auto dev = OpenSimDevice(
        DeviceUri::Parse(std::string("sim://phantom?F_ext=0.15") + (stiction ? "&c_static=0.2" : "")),
        kCalibration);
    dev->Configure();
    dev->Activate();
    DeviceSample s;
    ASSERT_EQ(dev->Read(&s), IoStatus::kOk);
    const auto c0 = s.encoder_counts;
    for (int i = 0; i < 2000; ++i) ASSERT_EQ(dev->Read(&s), IoStatus::kOk);
    if (stiction) {
      EXPECT_EQ(s.encoder_counts, c0);
    } else {
      EXPECT_GT(s.encoder_counts - c0, 100);
    }
  }
}

TEST(SimElementKeys, BadValuesNameTheUriKeyAndFix) {
  const auto msg = [](const std::string& uri) {
    try {
      OpenSimDevice(DeviceUri::Parse(uri), kCalibration);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(msg("sim://phantom?mode_f_hz=80&mode_mass_ratio=1"),
            "device URI 'sim://phantom?mode_f_hz=80&mode_mass_ratio=1': mode_mass_ratio (handle "
            "mass / total mass) must be in (0, 1) with a structural mode (mode_f_hz = 80 Hz), got "
            "1; e.g. 0.3 for a handle of 30 % of m");
  EXPECT_EQ(msg("sim://phantom?seed=1.5"),
            "device URI 'sim://phantom?seed=1.5': seed must be an integer in [0, 2^53], got '1.5'");
  EXPECT_EQ(msg("sim://phantom?enc_jitter_counts=0.5&delta=0"),
            "device URI 'sim://phantom?enc_jitter_counts=0.5&delta=0': enc_jitter_counts = 0.5 "
            "counts needs an encoder: set delta > 0 (the jitter is in counts of delta) or omit "
            "enc_jitter_counts");
}

}  // namespace
}  // namespace hapticrig
