// Opening devices by URI and registering transports (cpp/src/device/device_factory.cc).
#include "hapticrig/device/device_factory.h"

#include <gtest/gtest.h>

#include "hapticrig/transport/sim_device.h"

namespace hapticrig {
namespace {

const std::string kCalibration = std::string(HAPTICRIG_SOURCE_DIR) + "/calibration";

TEST(DeviceFactory, SimIsBuiltInAndBareNamesAreSimulated) {
  DeviceOpenOptions o;
  o.calibration_dir = kCalibration;
  auto a = OpenDevice("sim://phantom", o);
  EXPECT_EQ(a->Info().kind, "sim");
  auto b = OpenDevice("example", o);
  ASSERT_NE(dynamic_cast<SimDevice*>(b.get()), nullptr);
  EXPECT_EQ(dynamic_cast<SimDevice&>(*b).model().m_kg, 0.25);
}

TEST(DeviceFactory, UnknownSchemeListsTheRegisteredTransports) {
  try {
    OpenDevice("xyz://1");
    FAIL();
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("device URI 'xyz://1': unknown scheme 'xyz'; registered transports: "),
              std::string::npos)
        << msg;
    EXPECT_NE(msg.find("sim"), std::string::npos) << msg;
  }
}

TEST(DeviceFactory, RegisteredTransportIsDispatchedTo) {
  std::string seen;
  RegisterTransport("loopback", [&seen](const DeviceUri& uri, const DeviceOpenOptions& o) {
    seen = uri.target + "|" + o.calibration_dir;
    return std::unique_ptr<Device>(OpenSimDevice(DeviceUri::Parse("sim://phantom"), o.calibration_dir));
  });
  DeviceOpenOptions o;
  o.calibration_dir = kCalibration;
  auto d = OpenDevice("loopback://abc?x=1", o);
  EXPECT_EQ(seen, "abc|" + kCalibration);
  const auto names = RegisteredTransports();
  EXPECT_NE(std::find(names.begin(), names.end(), "loopback"), names.end());
  EXPECT_THROW(RegisterTransport("", nullptr), std::invalid_argument);
}

}  // namespace
}  // namespace hapticrig
