// The wire protocol (rig/protocol.md): layouts, round trips, and every
// rejection reason for every decoder.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "hapticrig_protocol.h"

namespace {

using Buf = std::vector<std::uint8_t>;

hr_state_report SomeState() {
  hr_state_report s{};
  s.status = HR_STATUS_FORCE_ENABLED | HR_STATUS_MEASURED_FORCE_VALID;
  s.sequence = 0xA1B2C3D4u;
  s.echoed_host_sequence = 77;
  s.timestamp_us = 0x0102030405060708ull;
  s.encoder_counts = -123456;
  s.measured_force_units = -1500;
  return s;
}

hr_command_report SomeCommand() {
  hr_command_report c{};
  c.flags = HR_COMMAND_ENABLE;
  c.host_sequence = 5;
  c.echoed_device_sequence = 4;
  c.force_units = -32767;
  c.watchdog_timeout_ms = 50;
  return c;
}

hr_description_report SomeDescription() {
  hr_description_report d{};
  d.report_period_us = 1000;
  d.counts_per_m = 130379.73f;  // 2 pi 10 mm / 8192 counts
  d.newtons_per_unit = 0.001f;
  d.max_force_units = 5000;
  d.picometres_per_count = 7669904;  // the same two to the picometre and nanonewton
  d.nanonewtons_per_unit = 1000000;
  std::strcpy(d.serial, "E66138935F2A3B2C");  // 16 characters, the maximum
  d.firmware_major = 1;
  d.firmware_minor = 2;
  d.firmware_patch = 3;
  return d;
}

Buf EncodeState(const hr_state_report& s) {
  Buf b(HR_REPORT_SIZE);
  EXPECT_EQ(hr_encode_state(&s, b.data()), HR_OK);
  return b;
}
Buf EncodeCommand(const hr_command_report& c) {
  Buf b(HR_REPORT_SIZE);
  EXPECT_EQ(hr_encode_command(&c, b.data()), HR_OK);
  return b;
}
Buf EncodeDescription(const hr_description_report& d) {
  Buf b(HR_REPORT_SIZE);
  EXPECT_EQ(hr_encode_description(&d, b.data()), HR_OK);
  return b;
}
// Re-seals a buffer after a deliberate edit, so that only the edit is wrong.
void Reseal(Buf* b) {
  const std::uint16_t crc = hr_crc16(b->data(), 62);
  (*b)[62] = crc & 0xFF;
  (*b)[63] = crc >> 8;
}

TEST(Crc16, MatchesTheCcittFalseCheckValue) {
  const char* check = "123456789";
  EXPECT_EQ(hr_crc16(reinterpret_cast<const std::uint8_t*>(check), 9), 0x29B1);
  EXPECT_EQ(hr_crc16(nullptr, 0), 0xFFFF);
}

TEST(ReportDescriptor, DeclaresThreeReportsOf63DataBytes) {
  EXPECT_EQ(HR_HID_REPORT_DESCRIPTOR_SIZE, 39u);
  EXPECT_EQ(hr_hid_report_descriptor[0], 0x06);  // Usage Page (vendor)
  EXPECT_EQ(hr_hid_report_descriptor[HR_HID_REPORT_DESCRIPTOR_SIZE - 1], 0xC0);
  int report_ids = 0, count63 = 0;
  for (unsigned i = 0; i + 1 < HR_HID_REPORT_DESCRIPTOR_SIZE; ++i) {
    if (hr_hid_report_descriptor[i] == 0x85) ++report_ids;
    if (hr_hid_report_descriptor[i] == 0x95 && hr_hid_report_descriptor[i + 1] == 63) ++count63;
  }
  EXPECT_EQ(report_ids, 3);
  EXPECT_EQ(count63, 3);
}

TEST(StateReport, LayoutIsLittleEndianAtTheDocumentedOffsets) {
  const Buf b = EncodeState(SomeState());
  EXPECT_EQ(b[0], HR_REPORT_ID_STATE);
  EXPECT_EQ(b[1], HR_PROTOCOL_VERSION);
  EXPECT_EQ(b[2], HR_STATUS_FORCE_ENABLED | HR_STATUS_MEASURED_FORCE_VALID);
  EXPECT_EQ(b[3], 0);
  EXPECT_EQ(b[4], 0xD4);  // sequence
  EXPECT_EQ(b[7], 0xA1);
  EXPECT_EQ(b[8], 77);    // echoed host sequence
  EXPECT_EQ(b[12], 0x08); // timestamp
  EXPECT_EQ(b[19], 0x01);
  std::int32_t counts;
  std::memcpy(&counts, &b[20], 4);  // the test host is little-endian
  EXPECT_EQ(counts, -123456);
  for (int i = 28; i < 62; ++i) EXPECT_EQ(b[i], 0) << "reserved byte " << i;
  EXPECT_EQ(b[62] | (b[63] << 8), hr_crc16(b.data(), 62));
}

TEST(StateReport, RoundTripsEveryField) {
  const hr_state_report in = SomeState();
  const Buf b = EncodeState(in);
  hr_state_report out{};
  ASSERT_EQ(hr_decode_state(b.data(), b.size(), &out), HR_OK);
  EXPECT_EQ(out.status, in.status);
  EXPECT_EQ(out.sequence, in.sequence);
  EXPECT_EQ(out.echoed_host_sequence, in.echoed_host_sequence);
  EXPECT_EQ(out.timestamp_us, in.timestamp_us);
  EXPECT_EQ(out.encoder_counts, in.encoder_counts);
  EXPECT_EQ(out.measured_force_units, in.measured_force_units);
}

TEST(CommandReport, RoundTripsEveryFieldAtTheDocumentedOffsets) {
  const hr_command_report in = SomeCommand();
  const Buf b = EncodeCommand(in);
  EXPECT_EQ(b[0], HR_REPORT_ID_COMMAND);
  EXPECT_EQ(b[2], HR_COMMAND_ENABLE);
  EXPECT_EQ(b[4], 5);
  EXPECT_EQ(b[8], 4);
  EXPECT_EQ(b[12] | (b[13] << 8), 0x8001);  // -32767 as two's complement
  EXPECT_EQ(b[14], 50);
  hr_command_report out{};
  ASSERT_EQ(hr_decode_command(b.data(), b.size(), &out), HR_OK);
  EXPECT_EQ(out.flags, in.flags);
  EXPECT_EQ(out.host_sequence, in.host_sequence);
  EXPECT_EQ(out.echoed_device_sequence, in.echoed_device_sequence);
  EXPECT_EQ(out.force_units, in.force_units);
  EXPECT_EQ(out.watchdog_timeout_ms, in.watchdog_timeout_ms);
}

TEST(DescriptionReport, RoundTripsEveryFieldIncludingA16CharacterSerial) {
  const hr_description_report in = SomeDescription();
  const Buf b = EncodeDescription(in);
  EXPECT_EQ(b[0], HR_REPORT_ID_DESCRIPTION);
  hr_description_report out{};
  ASSERT_EQ(hr_decode_description(b.data(), b.size(), &out), HR_OK);
  EXPECT_EQ(out.report_period_us, 1000);
  EXPECT_EQ(out.counts_per_m, 130379.73f);
  EXPECT_EQ(out.newtons_per_unit, 0.001f);
  EXPECT_EQ(out.max_force_units, 5000);
  EXPECT_STREQ(out.serial, "E66138935F2A3B2C");
  EXPECT_EQ(out.firmware_major, 1);
  EXPECT_EQ(out.firmware_minor, 2);
  EXPECT_EQ(out.firmware_patch, 3);
  EXPECT_EQ(out.picometres_per_count, 7669904u);
  EXPECT_EQ(out.nanonewtons_per_unit, 1000000u);
}

// Δ and the command unit travel as integers (bytes 36..39 pm/count, 40..43 nN/unit),
// so the host's doubles are the ones nearest the decimal values: 52.5 µm and
// 1 mN, which float32 cannot hold, come out bit for bit as a model file's.
TEST(DescriptionReport, CarriesTheResolutionsExactlyAsIntegers) {
  hr_description_report in = SomeDescription();
  in.picometres_per_count = 52'500'000;
  in.counts_per_m = static_cast<float>(1.0 / 52.5e-6);
  const Buf b = EncodeDescription(in);
  EXPECT_EQ(b[36] | b[37] << 8 | b[38] << 16 | static_cast<std::uint32_t>(b[39]) << 24, 52'500'000u);
  EXPECT_EQ(b[40] | b[41] << 8 | b[42] << 16 | static_cast<std::uint32_t>(b[43]) << 24, 1'000'000u);
  hr_description_report out{};
  ASSERT_EQ(hr_decode_description(b.data(), b.size(), &out), HR_OK);
  EXPECT_EQ(hr_metres_per_count(&out), 52.5e-6);
  EXPECT_EQ(hr_newtons_per_unit(&out), 0.001);
  EXPECT_NE(1.0 / static_cast<double>(out.counts_per_m), 52.5e-6);  // why the field exists
  EXPECT_NE(static_cast<double>(out.newtons_per_unit), 0.001);

  // 0 = not given (a firmware from before the fields): the float32 fields, widened.
  in.picometres_per_count = 0;
  in.nanonewtons_per_unit = 0;
  ASSERT_EQ(hr_decode_description(EncodeDescription(in).data(), HR_REPORT_SIZE, &out), HR_OK);
  EXPECT_EQ(hr_metres_per_count(&out), 1.0 / static_cast<double>(in.counts_per_m));
  EXPECT_EQ(hr_newtons_per_unit(&out), static_cast<double>(0.001f));
}

TEST(DescriptionReport, RejectsAnExactResolutionThatDisagreesWithItsFloat) {
  Buf out(HR_REPORT_SIZE);
  hr_description_report d = SomeDescription();
  d.picometres_per_count = 7669904 * 2;  // twice the float32 field's Δ
  EXPECT_EQ(hr_encode_description(&d, out.data()), HR_ERR_FIELD_RANGE);
  d = SomeDescription();
  d.nanonewtons_per_unit = 1001000;  // 0.1 % off the float32 unit
  EXPECT_EQ(hr_encode_description(&d, out.data()), HR_ERR_FIELD_RANGE);
  d.nanonewtons_per_unit = 1000000;  // float32 rounding of 0.001 is within the tolerance
  EXPECT_EQ(hr_encode_description(&d, out.data()), HR_OK);

  Buf b = EncodeDescription(SomeDescription());
  hr_description_report r;
  b[36] ^= 0x40;  // a firmware that sends a wrong Δ: refused, not used
  Reseal(&b);
  EXPECT_EQ(hr_decode_description(b.data(), b.size(), &r), HR_ERR_FIELD_RANGE);
  b = EncodeDescription(SomeDescription());
  b[35] = 1;  // the byte before the fields stays reserved
  Reseal(&b);
  EXPECT_EQ(hr_decode_description(b.data(), b.size(), &r), HR_ERR_RESERVED);
  b = EncodeDescription(SomeDescription());
  b[44] = 1;  // and so do the bytes after them
  Reseal(&b);
  EXPECT_EQ(hr_decode_description(b.data(), b.size(), &r), HR_ERR_RESERVED);
}

// Length, ID, version and CRC are checked in that order by every decoder.
TEST(Decoders, RejectFramingErrorsWithTheirReason) {
  struct Case {
    const char* name;
    Buf good;
    std::uint8_t id;
    hr_reason (*decode)(const Buf&);
  };
  const std::vector<Case> cases = {
      {"state", EncodeState(SomeState()), HR_REPORT_ID_STATE,
       [](const Buf& b) {
         hr_state_report s;
         return hr_decode_state(b.data(), b.size(), &s);
       }},
      {"command", EncodeCommand(SomeCommand()), HR_REPORT_ID_COMMAND,
       [](const Buf& b) {
         hr_command_report c;
         return hr_decode_command(b.data(), b.size(), &c);
       }},
      {"description", EncodeDescription(SomeDescription()), HR_REPORT_ID_DESCRIPTION,
       [](const Buf& b) {
         hr_description_report d;
         return hr_decode_description(b.data(), b.size(), &d);
       }},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    EXPECT_EQ(c.decode(c.good), HR_OK);
    EXPECT_EQ(c.decode(Buf()), HR_ERR_SHORT);
    EXPECT_EQ(c.decode(Buf(c.good.begin(), c.good.end() - 1)), HR_ERR_SHORT);
    Buf longer = c.good;
    longer.push_back(0);
    EXPECT_EQ(c.decode(longer), HR_ERR_LONG);
    Buf id = c.good;
    id[0] = static_cast<std::uint8_t>(c.id == 1 ? 2 : 1);
    Reseal(&id);
    EXPECT_EQ(c.decode(id), HR_ERR_REPORT_ID);
    for (std::uint8_t v : {0, 2, 255}) {
      Buf ver = c.good;
      ver[1] = v;
      Reseal(&ver);
      EXPECT_EQ(c.decode(ver), HR_ERR_VERSION) << "version " << int(v);
    }
    for (std::size_t i = 2; i < 64; ++i) {  // any single flipped bit fails the CRC
      Buf flip = c.good;
      flip[i] ^= 0x10;
      EXPECT_EQ(c.decode(flip), HR_ERR_CHECKSUM) << "byte " << i;
    }
    Buf reserved = c.good;
    reserved[50] = 1;  // reserved in all three
    Reseal(&reserved);
    EXPECT_EQ(c.decode(reserved), HR_ERR_RESERVED);
  }
  hr_state_report s;
  EXPECT_EQ(hr_decode_state(nullptr, 0, &s), HR_ERR_SHORT);
}

TEST(StateReport, RejectsUnknownStatusBitsAndAnUnflaggedMeasurement) {
  Buf b = EncodeState(SomeState());
  b[3] = 0x80;  // status bit 15
  Reseal(&b);
  hr_state_report s;
  EXPECT_EQ(hr_decode_state(b.data(), b.size(), &s), HR_ERR_RESERVED);
  hr_state_report bad = SomeState();
  bad.status = 0;  // measured force present but not flagged valid
  Buf out(HR_REPORT_SIZE, 0xEE);
  EXPECT_EQ(hr_encode_state(&bad, out.data()), HR_ERR_FIELD_RANGE);
  EXPECT_EQ(out[0], 0xEE);  // an encoder writes nothing on failure
  bad.status = 0x0020;
  bad.measured_force_units = 0;
  EXPECT_EQ(hr_encode_state(&bad, out.data()), HR_ERR_RESERVED);
}

TEST(CommandReport, RejectsOutOfRangeForceWatchdogAndFlags) {
  hr_command_report c = SomeCommand();
  Buf out(HR_REPORT_SIZE);
  c.force_units = std::numeric_limits<std::int16_t>::min();  // -32768 has no positive twin
  EXPECT_EQ(hr_encode_command(&c, out.data()), HR_ERR_FIELD_RANGE);
  c = SomeCommand();
  c.watchdog_timeout_ms = 0;
  EXPECT_EQ(hr_encode_command(&c, out.data()), HR_ERR_FIELD_RANGE);
  c.watchdog_timeout_ms = 1001;
  EXPECT_EQ(hr_encode_command(&c, out.data()), HR_ERR_FIELD_RANGE);
  c.watchdog_timeout_ms = 1000;
  EXPECT_EQ(hr_encode_command(&c, out.data()), HR_OK);
  c.flags = 0x02;
  EXPECT_EQ(hr_encode_command(&c, out.data()), HR_ERR_RESERVED);

  // The same rules on the decoding side, on bytes a buggy host might send.
  Buf b = EncodeCommand(SomeCommand());
  b[12] = 0x00;
  b[13] = 0x80;  // -32768
  Reseal(&b);
  hr_command_report d;
  EXPECT_EQ(hr_decode_command(b.data(), b.size(), &d), HR_ERR_FIELD_RANGE);
  b = EncodeCommand(SomeCommand());
  b[3] = 1;  // reserved byte after the flags
  Reseal(&b);
  EXPECT_EQ(hr_decode_command(b.data(), b.size(), &d), HR_ERR_RESERVED);
}

TEST(DescriptionReport, RejectsNonPhysicalScalesAndBadSerials) {
  Buf out(HR_REPORT_SIZE);
  auto encode = [&](void (*edit)(hr_description_report*)) {
    hr_description_report d = SomeDescription();
    edit(&d);
    return hr_encode_description(&d, out.data());
  };
  EXPECT_EQ(encode([](hr_description_report* d) { d->report_period_us = 0; }), HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->counts_per_m = 0.0f; }), HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->counts_per_m = -1.0f; }), HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->counts_per_m = NAN; }), HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->newtons_per_unit = INFINITY; }),
            HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->max_force_units = 0; }), HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->max_force_units = 32768; }),
            HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->serial[3] = '\n'; }), HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->serial[16] = 'X'; }), HR_ERR_FIELD_RANGE);
  EXPECT_EQ(encode([](hr_description_report* d) { d->serial[0] = '\0'; }), HR_OK);  // no serial

  Buf b = EncodeDescription(SomeDescription());
  hr_description_report d;
  b[16 + 4] = 0;  // NUL inside the serial with text after it
  Reseal(&b);
  EXPECT_EQ(hr_decode_description(b.data(), b.size(), &d), HR_ERR_FIELD_RANGE);
  b = EncodeDescription(SomeDescription());
  b[8 + 3] = 0xFF;  // newtons_per_unit becomes a NaN pattern
  b[8 + 2] = 0xFF;
  Reseal(&b);
  EXPECT_EQ(hr_decode_description(b.data(), b.size(), &d), HR_ERR_FIELD_RANGE);
}

TEST(Reasons, HaveDistinctNames) {
  std::set<std::string> names;
  for (int r = 0; r < HR_REASON_COUNT; ++r) {
    names.insert(hr_reason_name(static_cast<hr_reason>(r)));
  }
  EXPECT_EQ(names.size(), static_cast<std::size_t>(HR_REASON_COUNT));
  EXPECT_STREQ(hr_reason_name(HR_ERR_VERSION), "unknown protocol version");
  EXPECT_STREQ(hr_reason_name(static_cast<hr_reason>(999)), "unknown reason");
}

hr_reason Receive(hr_rx* rx, std::uint32_t seq) {
  hr_state_report s = SomeState();
  s.sequence = seq;
  const Buf b = EncodeState(s);
  hr_state_report out;
  return hr_rx_state(rx, b.data(), b.size(), &out);
}

// Sequence numbers: duplicates and older reports are rejected, gaps are
// counted as lost, and the 32-bit counter wraps without a false alarm.
TEST(Receiver, ClassifiesSequencesAndCountsEveryBuffer) {
  hr_rx rx;
  hr_rx_init(&rx);
  EXPECT_EQ(Receive(&rx, 10), HR_OK);  // the first report sets the origin
  EXPECT_EQ(Receive(&rx, 11), HR_OK);
  EXPECT_EQ(Receive(&rx, 11), HR_ERR_DUPLICATE);
  EXPECT_EQ(Receive(&rx, 9), HR_ERR_OUT_OF_ORDER);
  EXPECT_EQ(Receive(&rx, 15), HR_OK);  // 12, 13, 14 lost
  EXPECT_EQ(rx.counters.lost, 3u);
  const Buf junk(5, 0xAB);
  hr_state_report out;
  EXPECT_EQ(hr_rx_state(&rx, junk.data(), junk.size(), &out), HR_ERR_SHORT);
  EXPECT_EQ(rx.counters.received, 6u);
  EXPECT_EQ(rx.counters.accepted, 3u);
  EXPECT_EQ(rx.counters.rejected_total, 3u);
  EXPECT_EQ(rx.counters.rejected[HR_ERR_DUPLICATE], 1u);
  EXPECT_EQ(rx.counters.rejected[HR_ERR_OUT_OF_ORDER], 1u);
  EXPECT_EQ(rx.counters.rejected[HR_ERR_SHORT], 1u);

  hr_rx wrap;
  hr_rx_init(&wrap);
  EXPECT_EQ(Receive(&wrap, 0xFFFFFFFEu), HR_OK);
  EXPECT_EQ(Receive(&wrap, 0xFFFFFFFFu), HR_OK);
  EXPECT_EQ(Receive(&wrap, 0u), HR_OK);
  EXPECT_EQ(Receive(&wrap, 0xFFFFFFFFu), HR_ERR_OUT_OF_ORDER);
  EXPECT_EQ(wrap.counters.lost, 0u);
}

TEST(Receiver, CommandsFollowTheSameRules) {
  hr_rx rx;
  hr_rx_init(&rx);
  hr_command_report c = SomeCommand();
  hr_command_report out;
  Buf b = EncodeCommand(c);
  EXPECT_EQ(hr_rx_command(&rx, b.data(), b.size(), &out), HR_OK);
  EXPECT_EQ(hr_rx_command(&rx, b.data(), b.size(), &out), HR_ERR_DUPLICATE);
  c.host_sequence = 9;
  b = EncodeCommand(c);
  EXPECT_EQ(hr_rx_command(&rx, b.data(), b.size(), &out), HR_OK);
  EXPECT_EQ(out.host_sequence, 9u);
  EXPECT_EQ(rx.counters.lost, 3u);
}

}  // namespace
