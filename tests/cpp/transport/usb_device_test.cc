// UsbDevice (libusb): the framing and error handling that can be checked
// without a device. What this leaves uncovered is listed in the README
// ("libusb transport: what is tested").
#include "hapticrig/transport/usb_device.h"

#include <gtest/gtest.h>
#include <libusb-1.0/libusb.h>

#include <cstring>
#include <stdexcept>
#include <vector>

namespace hapticrig {
namespace {

TEST(UsbTransferStatus, TimeoutsAreNotErrorsAndAGoneDeviceIsADisconnection) {
  EXPECT_EQ(MapTransferStatus(LIBUSB_TRANSFER_COMPLETED), IoStatus::kOk);
  EXPECT_EQ(MapTransferStatus(LIBUSB_TRANSFER_TIMED_OUT), IoStatus::kTimeout);
  EXPECT_EQ(MapTransferStatus(LIBUSB_TRANSFER_CANCELLED), IoStatus::kTimeout);
  EXPECT_EQ(MapTransferStatus(LIBUSB_TRANSFER_NO_DEVICE), IoStatus::kDisconnected);
  EXPECT_EQ(MapTransferStatus(LIBUSB_TRANSFER_STALL), IoStatus::kProtocolError);
  EXPECT_EQ(MapTransferStatus(LIBUSB_TRANSFER_ERROR), IoStatus::kProtocolError);
  EXPECT_EQ(MapTransferStatus(LIBUSB_TRANSFER_OVERFLOW), IoStatus::kProtocolError);
  EXPECT_EQ(MapTransferStatus(42), IoStatus::kProtocolError);
  EXPECT_STREQ(DescribeTransferStatus(LIBUSB_TRANSFER_STALL), "endpoint stalled");
  EXPECT_STREQ(DescribeTransferStatus(LIBUSB_TRANSFER_NO_DEVICE), "no device");
  EXPECT_STREQ(DescribeTransferStatus(42), "unknown transfer status");
}

// Interrupt IN frames pass through the queue byte for byte into the same
// decoder as HID reports; a short or oversize frame stays detectable.
TEST(UsbFrameQueue, KeepsFramesInOrderAndTheirTrueLength) {
  UsbFrameQueue q;
  hr_state_report s{};
  s.sequence = 3;
  std::uint8_t report[HR_REPORT_SIZE];
  ASSERT_EQ(hr_encode_state(&s, report), HR_OK);
  q.Push(report, sizeof report);
  q.Push(report, 10);
  std::vector<std::uint8_t> big(200, 0xAA);
  q.Push(big.data(), big.size());
  UsbFrameQueue::Frame f;
  ASSERT_TRUE(q.Pop(&f));
  hr_state_report out;
  EXPECT_EQ(hr_decode_state(f.data.data(), f.length, &out), HR_OK);
  EXPECT_EQ(out.sequence, 3u);
  ASSERT_TRUE(q.Pop(&f));
  EXPECT_EQ(hr_decode_state(f.data.data(), f.length, &out), HR_ERR_SHORT);
  ASSERT_TRUE(q.Pop(&f));
  EXPECT_EQ(f.length, HR_REPORT_SIZE + 1);
  EXPECT_EQ(hr_decode_state(f.data.data(), f.length, &out), HR_ERR_LONG);
  EXPECT_FALSE(q.Pop(&f));
}

// When the tick falls behind, the oldest frames go first (counted): the
// newest sample is the one the loop wants.
TEST(UsbFrameQueue, OverflowDropsTheOldestAndCountsIt) {
  UsbFrameQueue q;
  for (std::uint32_t i = 0; i < UsbFrameQueue::kCapacity + 5; ++i) {
    std::uint8_t b[4];
    std::memcpy(b, &i, sizeof i);
    q.Push(b, sizeof b);
  }
  EXPECT_EQ(q.size(), UsbFrameQueue::kCapacity);
  EXPECT_EQ(q.dropped_overflow(), 5u);
  UsbFrameQueue::Frame f;
  ASSERT_TRUE(q.Pop(&f));
  std::uint32_t first;
  std::memcpy(&first, f.data.data(), sizeof first);
  EXPECT_EQ(first, 5u);
}

TEST(UsbDevice, RefusesBadOptionsByName) {
  try {
    UsbDevice d("usb://", UsbDeviceOptions{5, 50, 0, 200});
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "usb: in_transfers must be in [1, 16], got 0");
  }
}

// Either libusb cannot run here (no usbfs) or no rig 1209:0001 is attached;
// both end in a sentence that says what is wrong.
TEST(UsbDevice, ConfigureWithoutARigSaysSo) {
  UsbDevice dev("usb://1209:0001/ABSENT");
  try {
    dev.Configure();
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    const bool no_rig = m.find("usb: no rig usb://1209:0001/ABSENT is attached") == 0;
    const bool no_usbfs = m.find("usb: libusb cannot be initialised") == 0;
    EXPECT_TRUE(no_rig || no_usbfs) << m;
  }
  EXPECT_EQ(dev.state(), LifecycleState::kUnconfigured);
}

}  // namespace
}  // namespace hapticrig
