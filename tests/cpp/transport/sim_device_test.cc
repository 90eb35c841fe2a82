// The simulated device behind the Device lifecycle and its sim:// URIs
// (cpp/src/transport/sim_device.cc, device_uri.cc).
#include "hapticrig/transport/sim_device.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>

#include <unistd.h>

#include "hapticrig/transport/device_uri.h"

namespace hapticrig {
namespace {

const std::string kCalibration = std::string(HAPTICRIG_SOURCE_DIR) + "/calibration";

TEST(SimDevice, FirstReadIsTimeZeroThenOnePeriodPerRead) {
  auto dev = OpenSimDevice(DeviceUri::Parse("sim://phantom?v0=0.01"), kCalibration);
  DeviceSample s;
  EXPECT_EQ(dev->Read(&s), IoStatus::kRefused);  // unconfigured
  dev->Configure();
  EXPECT_EQ(dev->Write(1.0), IoStatus::kRefused);  // inactive: no force
  ASSERT_EQ(dev->Read(&s), IoStatus::kOk);
  EXPECT_EQ(s.device_time_us, 0);
  ASSERT_EQ(dev->Read(&s), IoStatus::kOk);
  EXPECT_EQ(s.device_time_us, 1000);
  EXPECT_EQ(s.sequence, 2u);
  // Phantom Δ = 52.5 µm, κ = 0.5: counts = floor(x/Δ + 0.5).
  EXPECT_EQ(s.encoder_counts, QuantizePosition(dev->plant().position_m(), 52.5e-6, 0.5));
  EXPECT_DOUBLE_EQ(s.position_m, s.encoder_counts * 52.5e-6);
  dev->Activate();
  EXPECT_EQ(dev->Write(std::nan("")), IoStatus::kInvalidCommand);
  EXPECT_EQ(dev->plant().command_N(), 0.0);
  const auto info = dev->Info();
  EXPECT_EQ(info.kind, "sim");
  EXPECT_EQ(info.uri, "sim://phantom?v0=0.01");
  EXPECT_DOUBLE_EQ(info.counts_per_m, 1 / 52.5e-6);
}

TEST(SimDevice, QueryOverridesTheModel) {
  auto dev = OpenSimDevice(
      DeviceUri::Parse("sim://phantom?m=0.12&b=0.2&c=0.05&delta=1.5e-3&td=0.005&kappa=0.25"
                       "&max_force=3&k_h=10&F_ext=0.01"),
      kCalibration);
  EXPECT_EQ(dev->model().m_kg, 0.12);
  EXPECT_EQ(dev->model().b_Ns_per_m, 0.2);
  EXPECT_EQ(dev->model().c_N, 0.05);
  EXPECT_EQ(dev->model().delta_m, 1.5e-3);
  EXPECT_EQ(dev->model().td_s, 0.005);
  EXPECT_EQ(dev->model().max_force_N, 3.0);
  EXPECT_EQ(dev->plant().parameters().kappa, 0.25);
  EXPECT_EQ(dev->plant().parameters().human.k_h_N_per_m, 10.0);
  auto file = OpenSimDevice(DeviceUri::Parse("sim://" + kCalibration + "/example/model.json"), "");
  EXPECT_EQ(file->model().m_kg, 0.25);
}

TEST(SimDevice, AModelFileRewrittenBetweenOpensIsReadAgain) {
  // Opening the same model file again reuses its parse only while the bytes
  // are the same: a rewrite of equal length (same size, and within the file
  // system's timestamp granularity) must still be seen.
  const std::string path = "/tmp/hapticrig_sim_device_test_" + std::to_string(::getpid()) + ".json";
  std::ifstream src(kCalibration + "/example/model.json");
  const std::string text((std::istreambuf_iterator<char>(src)), std::istreambuf_iterator<char>());
  const std::size_t at = text.find("0.25");
  ASSERT_NE(at, std::string::npos) << "example model's m = 0.25 kg not found";
  std::ofstream(path) << text;
  EXPECT_EQ(OpenSimDevice(DeviceUri::Parse("sim://" + path), "")->model().m_kg, 0.25);
  EXPECT_EQ(OpenSimDevice(DeviceUri::Parse("sim://" + path), "")->model().m_kg, 0.25);
  std::string changed = text;
  changed.replace(at, 4, "0.35");
  std::ofstream(path) << changed;
  EXPECT_EQ(OpenSimDevice(DeviceUri::Parse("sim://" + path), "")->model().m_kg, 0.35);
  std::remove(path.c_str());
}

TEST(SimDevice, BadUrisNameKeyAndValue) {
  const auto message = [](const std::string& uri) {
    try {
      OpenSimDevice(DeviceUri::Parse(uri), kCalibration);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message("sim://phantom?mass=1"),
            "device URI 'sim://phantom?mass=1': unknown key 'mass' (value '1'); accepted keys: m, "
            "b, c, delta, T, td, max_force, kappa, m_h, b_h, k_h, x_hand, F_ext, x0, v0, "
            "event_substeps, event_tolerance, mode_f_hz, mode_zeta, mode_mass_ratio, amp_bw_hz, "
            "c_static, enc_jitter_counts, seed, force_resolution");
  EXPECT_EQ(message("sim://phantom?m=abc"),
            "device URI 'sim://phantom?m=abc': value 'abc' of key 'm' is not a finite number");
  EXPECT_EQ(message("sim://phantom?delta=-1e-3"),
            "device URI 'sim://phantom?delta=-1e-3': quantization delta must be non-negative and "
            "finite, got -0.001 m");
  EXPECT_EQ(message("sim://phantom?kappa=2"),
            "device URI 'sim://phantom?kappa=2': encoder initialization kappa must be in [0, 1] "
            "(Fig. 3), got 2");
  EXPECT_EQ(message("sim://nosuch"),
            "device URI 'sim://nosuch': no shipped model 'nosuch' (looked for " + kCalibration +
                "/nosuch/model.json)");
  EXPECT_EQ(message("phantom"),
            "device URI 'phantom' has no scheme; expected e.g. sim://phantom, sim://FILE.json or "
            "hid://VID:PID");
}

// A rig's link carries the force in whole command units (rig_link.h); a simulated
// device given the same resolution applies the force the same way: round(F / r) r,
// half away from zero, and says so in its description.
TEST(SimDevice, ForceResolutionAppliesWholeCommandUnitsAsARigLinkDoes) {
  const double r = static_cast<double>(0.001f);  // the rig's float32 unit, widened
  char uri[96];
  std::snprintf(uri, sizeof(uri), "sim://phantom?force_resolution=%.17g", r);
  auto dev = OpenSimDevice(DeviceUri::Parse(uri), kCalibration);
  EXPECT_EQ(dev->Info().force_resolution_N, r);
  dev->Configure();
  dev->Activate();
  for (const double f : {0.0123456, -0.0123456, 0.0005, -0.0015, 2.0, 6.666666666}) {
    ASSERT_EQ(dev->Write(f), IoStatus::kOk);
    EXPECT_EQ(dev->plant().command_N(), std::round(f / r) * r) << f;
  }
  // without it the force goes through as given
  auto plain = OpenSimDevice(DeviceUri::Parse("sim://phantom"), kCalibration);
  EXPECT_EQ(plain->Info().force_resolution_N, 0.0);
  plain->Configure();
  plain->Activate();
  plain->Write(0.0123456);
  EXPECT_EQ(plain->plant().command_N(), 0.0123456);
  try {
    OpenSimDevice(DeviceUri::Parse("sim://phantom?force_resolution=-0.001"), kCalibration);
    ADD_FAILURE() << "a negative resolution was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()),
              "device URI 'sim://phantom?force_resolution=-0.001': sim device: force_resolution "
              "must be finite and >= 0 N (0: the force as given, e.g. 0.001 for a rig's 1 mN "
              "command unit), got -0.001");
  }
}

TEST(SimDevice, ResetStateRestartsAtTimeZero) {
  auto dev = OpenSimDevice(DeviceUri::Parse("sim://example"), kCalibration);
  dev->Configure();
  DeviceSample s;
  dev->Read(&s);
  dev->Read(&s);
  dev->ResetState(0.001, 0.0);
  dev->Read(&s);
  EXPECT_EQ(s.device_time_us, 0);
  EXPECT_EQ(dev->plant().position_m(), 0.001);
  EXPECT_EQ(dev->options().x0_m, 0.0);  // the configured initial state is kept
}

}  // namespace
}  // namespace hapticrig
