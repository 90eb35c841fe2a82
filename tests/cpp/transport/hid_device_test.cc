// HidDevice without an emulated device: options, URIs through the device
// factory, and the error when no rig is attached. The end-to-end behaviour is
// in hid_emulated_session.cc (umockdev).
#include "hapticrig/transport/hid_device.h"

#include <gtest/gtest.h>

#include <stdexcept>

#include "hapticrig/device/device_factory.h"
#include "hapticrig/transport/hardware_transports.h"
#include "hapticrig/transport/usb_device.h"

namespace hapticrig {
namespace {

std::string ErrorOf(void (*f)()) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "no error";
}

TEST(HidDevice, RefusesBadOptionsByName) {
  EXPECT_EQ(ErrorOf([] { HidDevice d("hid://", HidDeviceOptions{-1, 50}); }),
            "hid: read timeout must be in [0, 1000] ms, got -1 ms");
  EXPECT_EQ(ErrorOf([] { HidDevice d("hid://", HidDeviceOptions{5, 0}); }),
            "hid: watchdog timeout must be in [1, 1000] ms, got 0 ms");
  EXPECT_EQ(ErrorOf([] { HidDevice::FromPath(""); }),
            "hid: device path must not be empty (e.g. /dev/hidraw0)");
}

// hidapi enumerates the machine's real hidraw devices; no rig with the test
// product ID 1209:0001 (pid.codes' test PID) is attached to a CI machine.
TEST(HidDevice, ConfigureWithoutARigSaysSoAndStaysUnconfigured) {
  HidDevice dev("hid://1209:0001/ABSENT");
  try {
    dev.Configure();
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(),
                 "hid: no rig hid://1209:0001/ABSENT is attached (no rig with this VID:PID at "
                 "all); `hapticrig devices` lists attached rigs");
  }
  EXPECT_EQ(dev.state(), LifecycleState::kUnconfigured);
  DeviceSample s;
  EXPECT_EQ(dev.Read(&s), IoStatus::kRefused);
  EXPECT_EQ(dev.Write(0.0), IoStatus::kRefused);
}

TEST(HidDevice, OpeningAPathThatDoesNotExistNamesTheUdevRule) {
  auto dev = HidDevice::FromPath("/dev/hidraw-does-not-exist");
  try {
    dev->Configure();
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("hid: cannot open /dev/hidraw-does-not-exist"), std::string::npos) << m;
    EXPECT_NE(m.find("rig/udev/70-hapticrig.rules"), std::string::npos) << m;
  }
}

TEST(HardwareTransports, RegisterHidAndUsbWithTheDeviceFactory) {
  RegisterHardwareTransports();
  const auto schemes = RegisteredTransports();
  EXPECT_NE(std::find(schemes.begin(), schemes.end(), "hid"), schemes.end());
  EXPECT_NE(std::find(schemes.begin(), schemes.end(), "usb"), schemes.end());
  auto hid = OpenDevice("hid://1209:4852/SN1?watchdog_ms=20&read_timeout_ms=2");
  ASSERT_NE(dynamic_cast<HidDevice*>(hid.get()), nullptr);
  EXPECT_EQ(hid->Info().uri, "hid://1209:4852/SN1");
  EXPECT_EQ(hid->state(), LifecycleState::kUnconfigured);
  auto usb = OpenDevice("usb://1209:4853");
  ASSERT_NE(dynamic_cast<UsbDevice*>(usb.get()), nullptr);
  EXPECT_EQ(usb->Info().kind, "usb");
}

TEST(HardwareTransports, BadQueryKeysAreNamed) {
  RegisterHardwareTransports();
  EXPECT_EQ(ErrorOf([] { OpenDevice("hid://1209:4852?rate=5"); }),
            "device URI 'hid://1209:4852?rate=5': unknown key 'rate'; accepted keys: "
            "read_timeout_ms, watchdog_ms");
  EXPECT_EQ(ErrorOf([] { OpenDevice("usb://1209:4853?watchdog_ms=5000"); }),
            "device URI 'usb://1209:4853?watchdog_ms=5000': watchdog_ms must be a whole number "
            "in [1, 1000], got 5000");
}

}  // namespace
}  // namespace hapticrig
