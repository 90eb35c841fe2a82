// The reference firmware's portable logic (rig/firmware): clamp, enable,
// emergency stop and the device-side watchdog, driven as the MCU's 1 kHz tick
// and USB callbacks drive it.
#include <gtest/gtest.h>

#include <cstring>
#include <vector>

#include "hapticrig_firmware.h"

namespace {

hr_description_report Description() {
  hr_description_report d{};
  d.report_period_us = 1000;
  d.counts_per_m = 40000.0f;
  d.newtons_per_unit = 0.001f;
  d.max_force_units = 8000;
  std::strcpy(d.serial, "FW-TEST");
  d.firmware_major = 1;
  return d;
}

class Firmware : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_EQ(hr_fw_init(&fw_, &d_), HR_OK); }

  hr_reason Command(std::uint64_t now_us, std::int16_t units, bool enable = true,
                    std::uint16_t watchdog_ms = 10) {
    hr_command_report c{};
    c.flags = enable ? HR_COMMAND_ENABLE : 0;
    c.host_sequence = ++seq_;
    c.force_units = units;
    c.watchdog_timeout_ms = watchdog_ms;
    std::uint8_t b[HR_REPORT_SIZE];
    EXPECT_EQ(hr_encode_command(&c, b), HR_OK);
    std::memcpy(last_, b, sizeof b);
    return hr_fw_on_command(&fw_, b, sizeof b, now_us);
  }
  hr_state_report State(std::uint64_t now_us, std::int32_t counts = 0) {
    std::uint8_t b[HR_REPORT_SIZE];
    EXPECT_EQ(hr_fw_make_state(&fw_, now_us, counts, 0, 0, b), HR_OK);
    hr_state_report s{};
    EXPECT_EQ(hr_decode_state(b, sizeof b, &s), HR_OK);
    return s;
  }

  hr_description_report d_ = Description();
  hr_fw fw_{};
  std::uint32_t seq_ = 0;
  std::uint8_t last_[HR_REPORT_SIZE] = {};
};

TEST(FirmwareInit, RefusesAnInvalidDescription) {
  hr_description_report d = Description();
  d.max_force_units = 0;
  hr_fw fw;
  EXPECT_EQ(hr_fw_init(&fw, &d), HR_ERR_FIELD_RANGE);
}

TEST_F(Firmware, DrivesNothingBeforeTheFirstCommand) {
  EXPECT_EQ(hr_fw_update_output(&fw_, 5000, 0), 0);
  const hr_state_report s = State(5000, 42);
  EXPECT_EQ(s.status, 0);
  EXPECT_EQ(s.sequence, 0u);
  EXPECT_EQ(s.echoed_host_sequence, 0u);
  EXPECT_EQ(s.encoder_counts, 42);
  EXPECT_EQ(s.timestamp_us, 5000u);
}

TEST_F(Firmware, DrivesTheCommandedForceAndEchoesItsSequence) {
  ASSERT_EQ(Command(0, 1234), HR_OK);
  EXPECT_EQ(hr_fw_update_output(&fw_, 1000, 0), 1234);
  const hr_state_report s = State(1000);
  EXPECT_EQ(s.status, HR_STATUS_FORCE_ENABLED);
  EXPECT_EQ(s.echoed_host_sequence, 1u);
  EXPECT_EQ(State(2000).sequence, 1u);  // one STATE per tick, counted
  EXPECT_EQ(fw_.states_sent, 2u);
}

TEST_F(Firmware, ClampsToTheActuatorLimitAndSaysSo) {
  ASSERT_EQ(Command(0, 9000), HR_OK);
  EXPECT_EQ(hr_fw_update_output(&fw_, 0, 0), 8000);
  EXPECT_TRUE(State(0).status & HR_STATUS_FORCE_SATURATED);
  ASSERT_EQ(Command(0, -32767), HR_OK);
  EXPECT_EQ(hr_fw_update_output(&fw_, 0, 0), -8000);
  ASSERT_EQ(Command(0, 8000), HR_OK);  // at the limit is not saturated
  EXPECT_EQ(hr_fw_update_output(&fw_, 0, 0), 8000);
  EXPECT_FALSE(State(0).status & HR_STATUS_FORCE_SATURATED);
}

TEST_F(Firmware, DisabledCommandsDriveZero) {
  ASSERT_EQ(Command(0, 3000, /*enable=*/false), HR_OK);
  EXPECT_EQ(hr_fw_update_output(&fw_, 0, 0), 0);
  EXPECT_FALSE(State(0).status & HR_STATUS_FORCE_ENABLED);
}

// The watchdog trips strictly after the timeout and stays tripped until a new
// valid command arrives.
TEST_F(Firmware, WatchdogZeroesForceAfterTheTimeoutUntilTheNextCommand) {
  ASSERT_EQ(Command(1000, 2000, true, 10), HR_OK);
  EXPECT_EQ(hr_fw_update_output(&fw_, 11000, 0), 2000);  // exactly 10 ms: still fine
  EXPECT_EQ(hr_fw_update_output(&fw_, 11001, 0), 0);     // 10.001 ms: tripped
  EXPECT_TRUE(State(11001).status & HR_STATUS_WATCHDOG_TRIPPED);
  EXPECT_FALSE(State(11001).status & HR_STATUS_FORCE_ENABLED);
  EXPECT_EQ(hr_fw_update_output(&fw_, 500000, 0), 0);  // latched
  ASSERT_EQ(Command(500000, 2000, true, 10), HR_OK);  // re-armed
  EXPECT_EQ(hr_fw_update_output(&fw_, 501000, 0), 2000);
  EXPECT_FALSE(State(501000).status & HR_STATUS_WATCHDOG_TRIPPED);
}

// Only valid, in-order commands feed the watchdog: garbage and replays of an
// old command cannot keep the motor running.
TEST_F(Firmware, InvalidAndReplayedCommandsDoNotFeedTheWatchdog) {
  ASSERT_EQ(Command(0, 2000, true, 10), HR_OK);
  std::uint8_t replay[HR_REPORT_SIZE];
  std::memcpy(replay, last_, sizeof replay);
  const std::vector<std::uint8_t> junk(64, 0x02);
  EXPECT_EQ(hr_fw_on_command(&fw_, junk.data(), junk.size(), 5000), HR_ERR_VERSION);
  EXPECT_EQ(hr_fw_on_command(&fw_, replay, sizeof replay, 8000), HR_ERR_DUPLICATE);
  EXPECT_EQ(hr_fw_on_command(&fw_, replay, 20, 9000), HR_ERR_SHORT);
  EXPECT_EQ(hr_fw_update_output(&fw_, 10001, 0), 0);
  EXPECT_EQ(fw_.command_rx.counters.received, 4u);
  EXPECT_EQ(fw_.command_rx.counters.accepted, 1u);
  EXPECT_EQ(fw_.command_rx.counters.rejected_total, 3u);
}

TEST_F(Firmware, EmergencyStopOverridesEverythingWhileAsserted) {
  ASSERT_EQ(Command(0, 2000, true, 100), HR_OK);
  EXPECT_EQ(hr_fw_update_output(&fw_, 1000, 1), 0);
  const hr_state_report s = State(1000);
  EXPECT_TRUE(s.status & HR_STATUS_EMERGENCY_STOP);
  EXPECT_FALSE(s.status & HR_STATUS_FORCE_ENABLED);
  EXPECT_EQ(hr_fw_update_output(&fw_, 2000, 0), 2000);  // released: the last command holds
  EXPECT_FALSE(State(2000).status & HR_STATUS_EMERGENCY_STOP);
}

TEST_F(Firmware, ReportsMeasuredForceOnlyWhenValid) {
  std::uint8_t b[HR_REPORT_SIZE];
  ASSERT_EQ(hr_fw_make_state(&fw_, 0, 0, 1, -250, b), HR_OK);
  hr_state_report s{};
  ASSERT_EQ(hr_decode_state(b, sizeof b, &s), HR_OK);
  EXPECT_TRUE(s.status & HR_STATUS_MEASURED_FORCE_VALID);
  EXPECT_EQ(s.measured_force_units, -250);
  ASSERT_EQ(hr_fw_make_state(&fw_, 0, 0, 0, -250, b), HR_OK);
  ASSERT_EQ(hr_decode_state(b, sizeof b, &s), HR_OK);
  EXPECT_EQ(s.measured_force_units, 0);
}

TEST_F(Firmware, DescriptionFeatureReportDecodesToWhatWasConfigured) {
  std::uint8_t b[HR_REPORT_SIZE];
  ASSERT_EQ(hr_fw_make_description(&fw_, b), HR_OK);
  hr_description_report d{};
  ASSERT_EQ(hr_decode_description(b, sizeof b, &d), HR_OK);
  EXPECT_STREQ(d.serial, "FW-TEST");
  EXPECT_EQ(d.max_force_units, 8000);
  EXPECT_EQ(d.counts_per_m, 40000.0f);
}

}  // namespace
