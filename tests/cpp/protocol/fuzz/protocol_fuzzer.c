/* libFuzzer target for the rig protocol decoders, the receivers and the
 * firmware's command path. Invariants checked on every input:
 *  - no decoder reads outside the buffer or crashes (ASan/UBSan);
 *  - a buffer that decodes re-encodes to the identical 64 bytes;
 *  - receiver counters: received == accepted + rejected_total;
 *  - the firmware never drives more than its max_force_units.
 * The first byte chooses the mode; in "sealed" modes the fuzzer's bytes get a
 * valid report ID, version and CRC so the field checks behind the CRC are
 * reached too. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "hapticrig_firmware.h"
#include "hapticrig_protocol.h"

static void check(int ok) {
  if (!ok) abort();
}

static void seal(uint8_t* b, uint8_t id) {
  b[0] = id;
  b[1] = HR_PROTOCOL_VERSION;
  uint16_t crc = hr_crc16(b, 62);
  b[62] = (uint8_t)(crc & 0xFF);
  b[63] = (uint8_t)(crc >> 8);
}

static void roundtrip(const uint8_t* buf, size_t len) {
  uint8_t again[HR_REPORT_SIZE];
  hr_state_report s;
  if (hr_decode_state(buf, len, &s) == HR_OK) {
    check(hr_encode_state(&s, again) == HR_OK && memcmp(again, buf, HR_REPORT_SIZE) == 0);
  }
  hr_command_report c;
  if (hr_decode_command(buf, len, &c) == HR_OK) {
    check(hr_encode_command(&c, again) == HR_OK && memcmp(again, buf, HR_REPORT_SIZE) == 0);
  }
  hr_description_report d;
  if (hr_decode_description(buf, len, &d) == HR_OK) {
    check(hr_encode_description(&d, again) == HR_OK && memcmp(again, buf, HR_REPORT_SIZE) == 0);
  }
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static hr_rx rx;
  static hr_fw fw;
  static int initialised = 0;
  if (!initialised) {
    hr_description_report d;
    memset(&d, 0, sizeof d);
    d.report_period_us = 1000;
    d.counts_per_m = 40000.0f;
    d.newtons_per_unit = 0.001f;
    d.max_force_units = 8000;
    strcpy(d.serial, "FUZZ");
    check(hr_fw_init(&fw, &d) == HR_OK);
    hr_rx_init(&rx);
    initialised = 1;
  }
  if (size == 0) return 0;
  const uint8_t mode = data[0] % 4u;
  const uint8_t* body = data + 1;
  size_t n = size - 1;

  /* Decode exactly the bytes given (heap copy so ASan sees the true bounds). */
  uint8_t* raw = (uint8_t*)malloc(n ? n : 1);
  memcpy(raw, body, n);
  const uint8_t* in = raw;
  uint8_t sealed[HR_REPORT_SIZE];
  if (mode != 0) {
    memset(sealed, 0, sizeof sealed);
    memcpy(sealed, body, n < HR_REPORT_SIZE ? n : HR_REPORT_SIZE);
    static const uint8_t ids[4] = {0, HR_REPORT_ID_STATE, HR_REPORT_ID_COMMAND,
                                   HR_REPORT_ID_DESCRIPTION};
    seal(sealed, ids[mode]);
    in = sealed;
    n = HR_REPORT_SIZE;
  }
  roundtrip(in, n);

  hr_state_report s;
  hr_rx_state(&rx, in, n, &s);
  check(rx.counters.received == rx.counters.accepted + rx.counters.rejected_total);

  static uint64_t now_us = 0;
  now_us += 1000;
  hr_fw_on_command(&fw, in, n, now_us);
  int16_t u = hr_fw_update_output(&fw, now_us, (data[0] & 0x80) != 0);
  check(u <= 8000 && u >= -8000);
  uint8_t state[HR_REPORT_SIZE];
  check(hr_fw_make_state(&fw, now_us, (int32_t)size, 0, 0, state) == HR_OK);
  check(fw.command_rx.counters.received ==
        fw.command_rx.counters.accepted + fw.command_rx.counters.rejected_total);
  free(raw);
  return 0;
}
