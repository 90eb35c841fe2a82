// RigDevice, the one rig device of hid:// and usb://, over an in-memory
// ReportTransport that hands it encoded protocol reports (the real encoder of
// rig/protocol): the description names the device, a Read returns the newest
// queued report and counts the rest stale, "no report yet" is a timeout and
// not an error, a transport error says what the transport saw, and every
// command carries the force in the rig's units with ENABLE only while active.
#include "hapticrig/transport/rig_device.h"

#include <gtest/gtest.h>

#include <cstring>
#include <deque>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace hapticrig {
namespace {

using Report = std::vector<std::uint8_t>;

hr_description_report Description() {
  hr_description_report d{};
  d.report_period_us = 1000;
  d.counts_per_m = 40000.0f;
  d.newtons_per_unit = 0.001f;
  d.max_force_units = 8000;
  std::strcpy(d.serial, "MEM0001");
  d.firmware_major = 2;
  d.firmware_minor = 1;
  return d;
}

Report State(std::uint32_t seq, std::int32_t counts) {
  hr_state_report s{};
  s.sequence = seq;
  s.timestamp_us = seq * 1000u;
  s.encoder_counts = counts;
  Report b(HR_REPORT_SIZE);
  EXPECT_EQ(hr_encode_state(&s, b.data()), HR_OK);
  return b;
}

// Reports queued by the test; what the device wrote is kept.
struct MemoryLink {
  Report description;
  std::deque<Report> incoming;
  std::vector<Report> written;
  std::vector<int> write_waits_ms;
  std::vector<int> read_timeouts_ms;
  bool fail_reads = false;
  bool open = false;
};

class MemoryTransport final : public ReportTransport {
 public:
  explicit MemoryTransport(MemoryLink* link) : link_(link) {}
  std::size_t Open(std::uint8_t* description, std::size_t capacity) override {
    link_->open = true;
    const std::size_t n = std::min(capacity, link_->description.size());
    std::memcpy(description, link_->description.data(), n);
    return n;
  }
  void LearnSerial(const std::string& serial) override {
    if (serial_.empty()) serial_ = serial;
  }
  int ReadReport(std::uint8_t* buffer, std::size_t capacity, int timeout_ms) noexcept override {
    link_->read_timeouts_ms.push_back(timeout_ms);
    if (link_->fail_reads) {
      error_ = "cable out";
      return -1;
    }
    if (link_->incoming.empty()) return 0;
    const Report r = link_->incoming.front();
    link_->incoming.pop_front();
    const std::size_t n = std::min(capacity, r.size());
    std::memcpy(buffer, r.data(), n);
    return static_cast<int>(n);
  }
  int WriteReport(const std::uint8_t* report, std::size_t length, int wait_ms) noexcept override {
    link_->written.emplace_back(report, report + length);
    link_->write_waits_ms.push_back(wait_ms);
    return static_cast<int>(length);
  }
  void Close() noexcept override { link_->open = false; }
  IoStatus error_status() const noexcept override { return IoStatus::kDisconnected; }
  const char* error_text() const noexcept override { return error_.c_str(); }
  bool is_open() const noexcept override { return link_->open; }
  std::string uri() const override { return "mem://rig" + (serial_.empty() ? "" : "/" + serial_); }
  const char* kind() const noexcept override { return "mem"; }
  std::string name() const override { return "rig in memory"; }
  const char* description_source() const noexcept override { return "description report"; }

 private:
  MemoryLink* link_;
  std::string serial_;
  std::string error_;
};

std::unique_ptr<RigDevice> Open(MemoryLink* link, int read_timeout_ms = 7) {
  link->description.assign(HR_REPORT_SIZE, 0);
  const hr_description_report d = Description();
  EXPECT_EQ(hr_encode_description(&d, link->description.data()), HR_OK);
  RigDeviceOptions o;
  o.read_timeout_ms = read_timeout_ms;
  auto dev = std::make_unique<RigDevice>(std::make_unique<MemoryTransport>(link), o);
  dev->Configure();
  return dev;
}

hr_command_report Command(const Report& r) {
  hr_command_report c{};
  EXPECT_EQ(hr_decode_command(r.data(), r.size(), &c), HR_OK);
  return c;
}

TEST(RigDevice, TheDescriptionNamesTheDevice) {
  MemoryLink link;
  auto dev = Open(&link);
  const DeviceInfo i = dev->Info();
  EXPECT_EQ(i.uri, "mem://rig/MEM0001");  // the serial the description states
  EXPECT_EQ(i.kind, "mem");
  EXPECT_EQ(i.name, "rig in memory");
  EXPECT_EQ(i.serial, "MEM0001");
  EXPECT_EQ(i.counts_per_m, 40000.0);
  EXPECT_DOUBLE_EQ(i.max_force_N, 8000 * static_cast<double>(0.001f));
  EXPECT_DOUBLE_EQ(i.period_s, 1e-3);
}

TEST(RigDevice, AReadReturnsTheNewestReportAndCountsTheRestStale) {
  MemoryLink link;
  auto dev = Open(&link);
  for (std::uint32_t s = 1; s <= 3; ++s) link.incoming.push_back(State(s, 40 * s));
  DeviceSample sample;
  ASSERT_EQ(dev->Read(&sample), IoStatus::kOk);
  EXPECT_EQ(sample.sequence, 3u);
  EXPECT_EQ(sample.encoder_counts, 120);
  EXPECT_EQ(sample.position_m, 120 * (1.0 / 40000.0f));
  EXPECT_EQ(dev->counters().stale_drained, 2u);
  EXPECT_EQ(dev->counters().samples_used, 1u);
  // Nothing queued: one wait of read_timeout_ms, then "no report yet", which is not an error.
  link.read_timeouts_ms.clear();
  EXPECT_EQ(dev->Read(&sample), IoStatus::kTimeout);
  EXPECT_EQ(link.read_timeouts_ms, (std::vector<int>{0, 7}));
  EXPECT_EQ(dev->counters().read_timeouts, 1u);
  EXPECT_EQ(dev->last_error(), "");
}

TEST(RigDevice, OnlyMalformedReportsAreAProtocolErrorThatSaysSo) {
  MemoryLink link;
  auto dev = Open(&link);
  Report bad = State(1, 0);
  bad[10] ^= 0xFF;  // checksum no longer matches
  link.incoming.push_back(bad);
  link.incoming.push_back(Report(10, 0));  // short
  DeviceSample sample;
  EXPECT_EQ(dev->Read(&sample), IoStatus::kProtocolError);
  EXPECT_EQ(dev->last_error(), "mem://rig/MEM0001 protocol error: only malformed reports arrived");
  EXPECT_EQ(dev->counters().rejected_total, 2u);
}

TEST(RigDevice, ATransportErrorSaysWhatTheTransportSawAndSticks) {
  MemoryLink link;
  auto dev = Open(&link);
  dev->Activate();
  link.fail_reads = true;
  DeviceSample sample;
  EXPECT_EQ(dev->Read(&sample), IoStatus::kDisconnected);
  EXPECT_EQ(dev->last_error(), "mem://rig/MEM0001 disconnected: read failed: cable out");
  link.fail_reads = false;
  link.incoming.push_back(State(1, 0));
  EXPECT_EQ(dev->Read(&sample), IoStatus::kDisconnected);  // gone is gone
  EXPECT_EQ(dev->Write(1.0), IoStatus::kDisconnected);
}

TEST(RigDevice, CommandsCarryTheForceInRigUnitsAndEnableOnlyWhileActive) {
  MemoryLink link;
  auto dev = Open(&link);
  EXPECT_EQ(dev->Write(1.0), IoStatus::kRefused);  // inactive: no force
  dev->Activate();
  ASSERT_EQ(dev->Write(1.2344), IoStatus::kOk);
  ASSERT_EQ(dev->Write(-100.0), IoStatus::kOk);
  dev->Deactivate();
  dev->Shutdown();
  // Deactivate: zero force, then zero with ENABLE clear; shutdown: the safe stop, then a
  // last zero command the transport waits for.
  ASSERT_EQ(link.written.size(), 6u);
  const hr_command_report a = Command(link.written[0]);
  EXPECT_EQ(a.force_units, 1234);
  EXPECT_EQ(a.flags & HR_COMMAND_ENABLE, HR_COMMAND_ENABLE);
  EXPECT_EQ(a.host_sequence, 1u);
  EXPECT_EQ(a.watchdog_timeout_ms, 50);
  EXPECT_EQ(Command(link.written[1]).force_units, -8000);  // clamped to the rig's maximum
  for (int i = 2; i < 6; ++i) {
    const hr_command_report z = Command(link.written[i]);
    EXPECT_EQ(z.force_units, 0) << "command " << i;
    EXPECT_EQ(z.flags & HR_COMMAND_ENABLE, i == 2 ? HR_COMMAND_ENABLE : 0) << "command " << i;
  }
  EXPECT_EQ(link.write_waits_ms, (std::vector<int>{0, 0, 0, 0, 0, 50}));
  EXPECT_FALSE(link.open);
  EXPECT_EQ(dev->counters().commands_sent, 6u);
}

TEST(RigDevice, ARejectedDescriptionIsRefusedNamingItsReason) {
  MemoryLink link;
  link.description.assign(HR_REPORT_SIZE, 0);  // all zero: not a description report
  RigDevice dev(std::make_unique<MemoryTransport>(&link), RigDeviceOptions{});
  try {
    dev.Configure();
    FAIL() << "configured on a bad description";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("mem: mem://rig: description report rejected ("),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(link.open);
}

TEST(RigDevice, BadOptionsAreRefusedByName) {
  MemoryLink link;
  RigDeviceOptions o;
  o.read_timeout_ms = 2000;
  try {
    RigDevice dev(std::make_unique<MemoryTransport>(&link), o);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "mem: read timeout must be in [0, 1000] ms, got 2000 ms");
  }
}

}  // namespace
}  // namespace hapticrig
