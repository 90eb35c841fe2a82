/* hapticrig wire protocol v1: encoders, decoders, receivers. See the header. */
#include "hapticrig_protocol.h"

#include <string.h>
#ifdef __AVR__
#include <util/crc16.h>
#endif

/* ---- byte order helpers (little-endian on the wire) --------------------- */
static void put_u16(uint8_t* p, uint16_t v) {
  p[0] = (uint8_t)(v & 0xFFu);
  p[1] = (uint8_t)(v >> 8);
}
/* Constant shifts only: on an 8-bit MCU (the ATmega32u4 firmware) a shift by
 * a variable amount of a 32/64-bit value is a library loop per byte. */
static void put_u32(uint8_t* p, uint32_t v) {
  p[0] = (uint8_t)v;
  p[1] = (uint8_t)(v >> 8);
  p[2] = (uint8_t)(v >> 16);
  p[3] = (uint8_t)(v >> 24);
}
static void put_u64(uint8_t* p, uint64_t v) {
  put_u32(p, (uint32_t)v);
  put_u32(p + 4, (uint32_t)(v >> 32));
}
static uint16_t get_u16(const uint8_t* p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
static uint32_t get_u32(const uint8_t* p) {
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static uint64_t get_u64(const uint8_t* p) {
  return (uint64_t)get_u32(p) | ((uint64_t)get_u32(p + 4) << 32);
}
static void put_f32(uint8_t* p, float f) {
  uint32_t bits;
  memcpy(&bits, &f, sizeof bits);
  put_u32(p, bits);
}
static float get_f32(const uint8_t* p) {
  uint32_t bits = get_u32(p);
  float f;
  memcpy(&f, &bits, sizeof f);
  return f;
}
/* Finite and > 0, tested on the bit pattern so no FP environment is needed. */
static int f32_positive_finite(float f) {
  uint32_t bits;
  memcpy(&bits, &f, sizeof bits);
  if (bits & 0x80000000u) return 0;                   /* negative or -0 */
  if ((bits & 0x7F800000u) == 0x7F800000u) return 0;  /* inf or NaN */
  return bits != 0u;                                  /* +0 */
}
static int all_zero(const uint8_t* p, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    if (p[i] != 0u) return 0;
  }
  return 1;
}

/* ---- layout (byte offsets) ---------------------------------------------- */
enum {
  OFF_ID = 0,
  OFF_VERSION = 1,
  OFF_CRC = 62,
  /* STATE */
  ST_STATUS = 2,
  ST_SEQ = 4,
  ST_ECHO = 8,
  ST_TIME = 12,
  ST_ENCODER = 20,
  ST_FORCE = 24,
  ST_RESERVED = 28,
  /* COMMAND */
  CM_FLAGS = 2,
  CM_RESERVED0 = 3,
  CM_SEQ = 4,
  CM_ECHO = 8,
  CM_FORCE = 12,
  CM_WATCHDOG = 14,
  CM_RESERVED = 16,
  /* DESCRIPTION */
  DS_PERIOD = 2,
  DS_COUNTS = 4,
  DS_NEWTONS = 8,
  DS_MAXF = 12,
  DS_RESERVED0 = 14,
  DS_SERIAL = 16,
  DS_FW = 32,
  DS_RESERVED1 = 35,
  DS_PICOMETRES = 36,
  DS_NANONEWTONS = 40,
  DS_RESERVED = 44
};

const uint8_t hr_hid_report_descriptor[HR_HID_REPORT_DESCRIPTOR_SIZE] = {
    0x06, 0x00, 0xFF,  /* Usage Page (Vendor 0xFF00) */
    0x09, 0x01,        /* Usage (rig) */
    0xA1, 0x01,        /* Collection (Application) */
    0x15, 0x00,        /*   Logical Minimum (0) */
    0x26, 0xFF, 0x00,  /*   Logical Maximum (255) */
    0x75, 0x08,        /*   Report Size (8) */
    0x85, HR_REPORT_ID_STATE,
    0x09, 0x02,        /*   Usage (state) */
    0x95, 0x3F,        /*   Report Count (63) */
    0x81, 0x02,        /*   Input (Data, Var, Abs) */
    0x85, HR_REPORT_ID_COMMAND,
    0x09, 0x03,        /*   Usage (command) */
    0x95, 0x3F,        /*   Report Count (63) */
    0x91, 0x02,        /*   Output (Data, Var, Abs) */
    0x85, HR_REPORT_ID_DESCRIPTION,
    0x09, 0x04,        /*   Usage (description) */
    0x95, 0x3F,        /*   Report Count (63) */
    0xB1, 0x02,        /*   Feature (Data, Var, Abs) */
    0xC0               /* End Collection */
};
_Static_assert(sizeof hr_hid_report_descriptor == HR_HID_REPORT_DESCRIPTOR_SIZE,
               "HR_HID_REPORT_DESCRIPTOR_SIZE must match the descriptor");

const char* hr_reason_name(hr_reason reason) {
  switch (reason) {
    case HR_OK: return "ok";
    case HR_ERR_SHORT: return "short report";
    case HR_ERR_LONG: return "long report";
    case HR_ERR_REPORT_ID: return "wrong report id";
    case HR_ERR_VERSION: return "unknown protocol version";
    case HR_ERR_CHECKSUM: return "checksum mismatch";
    case HR_ERR_RESERVED: return "reserved bits set";
    case HR_ERR_FIELD_RANGE: return "field out of range";
    case HR_ERR_DUPLICATE: return "duplicate sequence";
    case HR_ERR_OUT_OF_ORDER: return "out-of-order sequence";
    case HR_REASON_COUNT: break;
  }
  return "unknown reason";
}

uint16_t hr_crc16(const uint8_t* data, size_t n) {
  uint16_t crc = 0xFFFFu;
#ifdef __AVR__
  /* avr-libc's hand-written CRC-16/XMODEM step (polynomial 0x1021, MSB first):
   * the same result as the loop below at ~1/6 of its cycles on the 8-bit core. */
  for (size_t i = 0; i < n; ++i) crc = _crc_xmodem_update(crc, data[i]);
#else
  for (size_t i = 0; i < n; ++i) {
    crc ^= (uint16_t)((uint16_t)data[i] << 8);
    for (int b = 0; b < 8; ++b) {
      crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
  }
#endif
  return crc;
}

static void seal(uint8_t* out) { put_u16(out + OFF_CRC, hr_crc16(out, OFF_CRC)); }

/* Length, report ID, version, CRC: common to every decoder, in that order. */
static hr_reason check_frame(const uint8_t* buf, size_t len, uint8_t id) {
  if (len < HR_REPORT_SIZE) return HR_ERR_SHORT;
  if (len > HR_REPORT_SIZE) return HR_ERR_LONG;
  if (buf[OFF_ID] != id) return HR_ERR_REPORT_ID;
  if (buf[OFF_VERSION] != HR_PROTOCOL_VERSION) return HR_ERR_VERSION;
  if (get_u16(buf + OFF_CRC) != hr_crc16(buf, OFF_CRC)) return HR_ERR_CHECKSUM;
  return HR_OK;
}

/* ---- STATE -------------------------------------------------------------- */
static hr_reason validate_state(const hr_state_report* s) {
  if (s->status & (uint16_t)~HR_STATUS_KNOWN_MASK) return HR_ERR_RESERVED;
  if (!(s->status & HR_STATUS_MEASURED_FORCE_VALID) && s->measured_force_units != 0) {
    return HR_ERR_FIELD_RANGE;
  }
  return HR_OK;
}

hr_reason hr_encode_state(const hr_state_report* in, uint8_t out[HR_REPORT_SIZE]) {
  hr_reason r = validate_state(in);
  if (r != HR_OK) return r;
  memset(out, 0, HR_REPORT_SIZE);
  out[OFF_ID] = HR_REPORT_ID_STATE;
  out[OFF_VERSION] = HR_PROTOCOL_VERSION;
  put_u16(out + ST_STATUS, in->status);
  put_u32(out + ST_SEQ, in->sequence);
  put_u32(out + ST_ECHO, in->echoed_host_sequence);
  put_u64(out + ST_TIME, in->timestamp_us);
  put_u32(out + ST_ENCODER, (uint32_t)in->encoder_counts);
  put_u32(out + ST_FORCE, (uint32_t)in->measured_force_units);
  seal(out);
  return HR_OK;
}

hr_reason hr_decode_state(const uint8_t* buf, size_t len, hr_state_report* out) {
  hr_reason r = check_frame(buf, len, HR_REPORT_ID_STATE);
  if (r != HR_OK) return r;
  if (!all_zero(buf + ST_RESERVED, OFF_CRC - ST_RESERVED)) return HR_ERR_RESERVED;
  hr_state_report s;
  s.status = get_u16(buf + ST_STATUS);
  s.sequence = get_u32(buf + ST_SEQ);
  s.echoed_host_sequence = get_u32(buf + ST_ECHO);
  s.timestamp_us = get_u64(buf + ST_TIME);
  s.encoder_counts = (int32_t)get_u32(buf + ST_ENCODER);
  s.measured_force_units = (int32_t)get_u32(buf + ST_FORCE);
  r = validate_state(&s);
  if (r != HR_OK) return r;
  *out = s;
  return HR_OK;
}

/* ---- COMMAND ------------------------------------------------------------ */
static hr_reason validate_command(const hr_command_report* c) {
  if (c->flags & (uint8_t)~HR_COMMAND_KNOWN_MASK) return HR_ERR_RESERVED;
  if (c->force_units < -HR_FORCE_UNITS_MAX) return HR_ERR_FIELD_RANGE;
  if (c->watchdog_timeout_ms < HR_WATCHDOG_MS_MIN || c->watchdog_timeout_ms > HR_WATCHDOG_MS_MAX) {
    return HR_ERR_FIELD_RANGE;
  }
  return HR_OK;
}

hr_reason hr_encode_command(const hr_command_report* in, uint8_t out[HR_REPORT_SIZE]) {
  hr_reason r = validate_command(in);
  if (r != HR_OK) return r;
  memset(out, 0, HR_REPORT_SIZE);
  out[OFF_ID] = HR_REPORT_ID_COMMAND;
  out[OFF_VERSION] = HR_PROTOCOL_VERSION;
  out[CM_FLAGS] = in->flags;
  put_u32(out + CM_SEQ, in->host_sequence);
  put_u32(out + CM_ECHO, in->echoed_device_sequence);
  put_u16(out + CM_FORCE, (uint16_t)in->force_units);
  put_u16(out + CM_WATCHDOG, in->watchdog_timeout_ms);
  seal(out);
  return HR_OK;
}

hr_reason hr_decode_command(const uint8_t* buf, size_t len, hr_command_report* out) {
  hr_reason r = check_frame(buf, len, HR_REPORT_ID_COMMAND);
  if (r != HR_OK) return r;
  if (buf[CM_RESERVED0] != 0u || !all_zero(buf + CM_RESERVED, OFF_CRC - CM_RESERVED)) {
    return HR_ERR_RESERVED;
  }
  hr_command_report c;
  c.flags = buf[CM_FLAGS];
  c.host_sequence = get_u32(buf + CM_SEQ);
  c.echoed_device_sequence = get_u32(buf + CM_ECHO);
  c.force_units = (int16_t)get_u16(buf + CM_FORCE);
  c.watchdog_timeout_ms = get_u16(buf + CM_WATCHDOG);
  r = validate_command(&c);
  if (r != HR_OK) return r;
  *out = c;
  return HR_OK;
}

/* ---- DESCRIPTION -------------------------------------------------------- */
static hr_reason validate_serial(const char* serial) {
  size_t i = 0;
  for (; i < HR_SERIAL_LEN && serial[i] != '\0'; ++i) {
    unsigned char ch = (unsigned char)serial[i];
    if (ch < 0x20u || ch > 0x7Eu) return HR_ERR_FIELD_RANGE;
  }
  return serial[i] == '\0' ? HR_OK : HR_ERR_FIELD_RANGE; /* terminated within 16 */
}

double hr_metres_per_count(const hr_description_report* d) {
  return d->picometres_per_count != 0u ? (double)d->picometres_per_count / 1e12
                                       : 1.0 / (double)d->counts_per_m;
}

double hr_newtons_per_unit(const hr_description_report* d) {
  return d->nanonewtons_per_unit != 0u ? (double)d->nanonewtons_per_unit / 1e9
                                       : (double)d->newtons_per_unit;
}

/* An exact integer resolution (0: not given) agrees with its float32 field:
 * exact · unit equals the field (or its reciprocal, for counts per metre). */
static int agrees(uint32_t exact, double unit, float field, int reciprocal) {
  if (exact == 0u) return 1;
  const double value = (double)exact * unit;
  const double ratio = reciprocal ? value * (double)field : value / (double)field;
  const double error = ratio > 1.0 ? ratio - 1.0 : 1.0 - ratio;
  return error <= HR_EXACT_RESOLUTION_TOLERANCE;
}

static hr_reason validate_description(const hr_description_report* d) {
  if (d->report_period_us == 0u) return HR_ERR_FIELD_RANGE;
  if (!f32_positive_finite(d->counts_per_m) || !f32_positive_finite(d->newtons_per_unit)) {
    return HR_ERR_FIELD_RANGE;
  }
  if (d->max_force_units == 0u || d->max_force_units > HR_FORCE_UNITS_MAX) {
    return HR_ERR_FIELD_RANGE;
  }
  if (!agrees(d->picometres_per_count, 1e-12, d->counts_per_m, 1) ||
      !agrees(d->nanonewtons_per_unit, 1e-9, d->newtons_per_unit, 0)) {
    return HR_ERR_FIELD_RANGE;
  }
  return validate_serial(d->serial);
}

hr_reason hr_encode_description(const hr_description_report* in, uint8_t out[HR_REPORT_SIZE]) {
  hr_reason r = validate_description(in);
  if (r != HR_OK) return r;
  memset(out, 0, HR_REPORT_SIZE);
  out[OFF_ID] = HR_REPORT_ID_DESCRIPTION;
  out[OFF_VERSION] = HR_PROTOCOL_VERSION;
  put_u16(out + DS_PERIOD, in->report_period_us);
  put_f32(out + DS_COUNTS, in->counts_per_m);
  put_f32(out + DS_NEWTONS, in->newtons_per_unit);
  put_u16(out + DS_MAXF, in->max_force_units);
  for (size_t i = 0; i < HR_SERIAL_LEN && in->serial[i] != '\0'; ++i) {
    out[DS_SERIAL + i] = (uint8_t)in->serial[i];
  }
  out[DS_FW + 0] = in->firmware_major;
  out[DS_FW + 1] = in->firmware_minor;
  out[DS_FW + 2] = in->firmware_patch;
  put_u32(out + DS_PICOMETRES, in->picometres_per_count);
  put_u32(out + DS_NANONEWTONS, in->nanonewtons_per_unit);
  seal(out);
  return HR_OK;
}

hr_reason hr_decode_description(const uint8_t* buf, size_t len, hr_description_report* out) {
  hr_reason r = check_frame(buf, len, HR_REPORT_ID_DESCRIPTION);
  if (r != HR_OK) return r;
  if (get_u16(buf + DS_RESERVED0) != 0u || buf[DS_RESERVED1] != 0u ||
      !all_zero(buf + DS_RESERVED, OFF_CRC - DS_RESERVED)) {
    return HR_ERR_RESERVED;
  }
  hr_description_report d;
  memset(&d, 0, sizeof d);
  d.report_period_us = get_u16(buf + DS_PERIOD);
  d.counts_per_m = get_f32(buf + DS_COUNTS);
  d.newtons_per_unit = get_f32(buf + DS_NEWTONS);
  d.max_force_units = get_u16(buf + DS_MAXF);
  /* Serial: printable bytes, then NUL padding only. */
  size_t n = 0;
  while (n < HR_SERIAL_LEN && buf[DS_SERIAL + n] != 0u) ++n;
  if (!all_zero(buf + DS_SERIAL + n, HR_SERIAL_LEN - n)) return HR_ERR_FIELD_RANGE;
  memcpy(d.serial, buf + DS_SERIAL, n);
  d.serial[n] = '\0';
  d.firmware_major = buf[DS_FW + 0];
  d.firmware_minor = buf[DS_FW + 1];
  d.firmware_patch = buf[DS_FW + 2];
  d.picometres_per_count = get_u32(buf + DS_PICOMETRES);
  d.nanonewtons_per_unit = get_u32(buf + DS_NANONEWTONS);
  r = validate_description(&d);
  if (r != HR_OK) return r;
  *out = d;
  return HR_OK;
}

/* ---- receivers ---------------------------------------------------------- */
void hr_rx_init(hr_rx* rx) { memset(rx, 0, sizeof *rx); }

static hr_reason count(hr_rx* rx, hr_reason r) {
  if (r == HR_OK) {
    ++rx->counters.accepted;
  } else {
    ++rx->counters.rejected[r];
    ++rx->counters.rejected_total;
  }
  return r;
}

static hr_reason sequence_check(hr_rx* rx, uint32_t seq) {
  if (rx->have_last) {
    int32_t d = (int32_t)(seq - rx->last_sequence);
    if (d == 0) return HR_ERR_DUPLICATE;
    if (d < 0) return HR_ERR_OUT_OF_ORDER;
    rx->counters.lost += (uint32_t)(d - 1);
  }
  rx->last_sequence = seq;
  rx->have_last = 1;
  return HR_OK;
}

hr_reason hr_rx_state(hr_rx* rx, const uint8_t* buf, size_t len, hr_state_report* out) {
  ++rx->counters.received;
  hr_state_report s;
  hr_reason r = hr_decode_state(buf, len, &s);
  if (r == HR_OK) r = sequence_check(rx, s.sequence);
  if (r == HR_OK) *out = s;
  return count(rx, r);
}

hr_reason hr_rx_command(hr_rx* rx, const uint8_t* buf, size_t len, hr_command_report* out) {
  ++rx->counters.received;
  hr_command_report c;
  hr_reason r = hr_decode_command(buf, len, &c);
  if (r == HR_OK) r = sequence_check(rx, c.host_sequence);
  if (r == HR_OK) *out = c;
  return count(rx, r);
}
