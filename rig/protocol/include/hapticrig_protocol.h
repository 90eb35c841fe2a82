/*
 * hapticrig wire protocol, version 1 (see rig/protocol.md for the prose).
 *
 * Pure C11, no I/O, no allocation, no floating-point maths beyond copying the
 * IEEE-754 bit patterns of the description report: the same file is compiled
 * into the host library (hapticrig_core) and into the reference firmware.
 *
 * Three 64-byte reports, each starting with its HID report ID and ending with
 * a CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 0..61, little-endian:
 *
 *   STATE       (ID 0x01, input,   device -> host, every report period)
 *   COMMAND     (ID 0x02, output,  host -> device, once per host tick)
 *   DESCRIPTION (ID 0x03, feature, device -> host on request)
 *
 * Decoders reject, with a reason code, any buffer that is not exactly 64
 * bytes, carries another report ID or protocol version, fails the CRC, sets a
 * reserved bit/byte or holds a field out of its documented range. Receivers
 * (hr_rx_*) add the sequence check (duplicate, out of order, gap = lost) and
 * count every outcome in hr_counters.
 */
#ifndef HAPTICRIG_PROTOCOL_H_
#define HAPTICRIG_PROTOCOL_H_

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- identity ---------------------------------------------------------- */
#define HR_PROTOCOL_VERSION 1u
#define HR_REPORT_SIZE 64u /* bytes, report ID included */

/* pid.codes vendor ID; the product IDs are this project's choice (rig/protocol.md). */
#define HR_USB_VID 0x1209u
#define HR_USB_PID_HID 0x4852u    /* HID-class firmware (hidapi, hid://) */
#define HR_USB_PID_VENDOR 0x4853u /* vendor-class firmware (libusb, usb://) */

#define HR_REPORT_ID_STATE 0x01u
#define HR_REPORT_ID_COMMAND 0x02u
#define HR_REPORT_ID_DESCRIPTION 0x03u

/* Vendor-class firmware: interrupt endpoints and the control request that
 * returns the DESCRIPTION report (bmRequestType 0xC1: IN, vendor, interface).
 * The OUT endpoint is number 2, not 1: controllers whose endpoints have one
 * direction each (the ATmega32u4's) cannot have both 0x81 and 0x01. */
#define HR_USB_EP_STATE_IN 0x81u
#define HR_USB_EP_COMMAND_OUT 0x02u
#define HR_USB_REQUEST_GET_DESCRIPTION 0x01u

/* The HID report descriptor both the firmware and the emulated device present:
 * vendor usage page 0xFF00, report IDs 1 (input), 2 (output), 3 (feature), each
 * 63 data bytes after the ID byte. */
#define HR_HID_REPORT_DESCRIPTOR_SIZE 39u
extern const uint8_t hr_hid_report_descriptor[HR_HID_REPORT_DESCRIPTOR_SIZE];

/* ---- STATE status flags (16 bits) -------------------------------------- */
#define HR_STATUS_WATCHDOG_TRIPPED 0x0001u   /* no command within the timeout: force is zero */
#define HR_STATUS_FORCE_SATURATED 0x0002u    /* the command exceeded max_force and was clamped */
#define HR_STATUS_EMERGENCY_STOP 0x0004u     /* e-stop input active: force is zero */
#define HR_STATUS_FORCE_ENABLED 0x0008u      /* the amplifier is being driven */
#define HR_STATUS_MEASURED_FORCE_VALID 0x0010u /* measured_force_units holds a measurement */
#define HR_STATUS_KNOWN_MASK 0x001Fu

/* ---- COMMAND flags (8 bits) -------------------------------------------- */
#define HR_COMMAND_ENABLE 0x01u
#define HR_COMMAND_KNOWN_MASK 0x01u

/* ---- field ranges ------------------------------------------------------- */
#define HR_FORCE_UNITS_MAX 32767     /* |force command| limit, command units */
#define HR_WATCHDOG_MS_MIN 1u
#define HR_WATCHDOG_MS_MAX 1000u
#define HR_SERIAL_LEN 16u            /* ASCII, NUL-padded */

/* ---- reasons ------------------------------------------------------------ */
typedef enum hr_reason {
  HR_OK = 0,
  HR_ERR_SHORT,          /* fewer than 64 bytes */
  HR_ERR_LONG,           /* more than 64 bytes */
  HR_ERR_REPORT_ID,      /* not the report ID this decoder reads */
  HR_ERR_VERSION,        /* unknown protocol version */
  HR_ERR_CHECKSUM,       /* CRC mismatch: corrupted in transit */
  HR_ERR_RESERVED,       /* a reserved bit or byte is set */
  HR_ERR_FIELD_RANGE,    /* a field outside its documented range */
  HR_ERR_DUPLICATE,      /* same sequence number as the previous report */
  HR_ERR_OUT_OF_ORDER,   /* sequence number older than the previous report */
  HR_REASON_COUNT
} hr_reason;

/* Stable lower-case name ("short", "unknown version", ...); never NULL. */
const char* hr_reason_name(hr_reason reason);

/* ---- typed reports ------------------------------------------------------ */
typedef struct hr_state_report {
  uint16_t status;              /* HR_STATUS_* bits */
  uint32_t sequence;            /* device report counter, +1 per report, wraps */
  uint32_t echoed_host_sequence;/* newest valid COMMAND sequence seen (0: none yet) */
  uint64_t timestamp_us;        /* device clock [µs] when the encoder was sampled */
  int32_t encoder_counts;       /* raw encoder count */
  int32_t measured_force_units; /* measured force, command units; 0 unless VALID flag */
} hr_state_report;

typedef struct hr_command_report {
  uint8_t flags;                /* HR_COMMAND_* bits */
  uint32_t host_sequence;       /* host command counter, +1 per command, starts at 1 */
  uint32_t echoed_device_sequence; /* STATE sequence the command was computed from */
  int16_t force_units;          /* commanded force, command units, |.| <= 32767 */
  uint16_t watchdog_timeout_ms; /* device zeroes force if no command for this long */
} hr_command_report;

typedef struct hr_description_report {
  uint16_t report_period_us;    /* STATE period [µs], > 0 (1000 at full speed) */
  float counts_per_m;           /* encoder resolution 1/Δ [counts/m], finite > 0 */
  float newtons_per_unit;       /* force per command unit [N], finite > 0 */
  uint16_t max_force_units;     /* actuator clamp, 1..32767 command units */
  char serial[HR_SERIAL_LEN + 1u]; /* printable ASCII, NUL-terminated */
  uint8_t firmware_major, firmware_minor, firmware_patch;
  /* The same two resolutions exactly, as integers (0: not given; the host then
   * uses the float32 fields). When given, each must agree with its float32
   * field within HR_EXACT_RESOLUTION_TOLERANCE. */
  uint32_t picometres_per_count;  /* Δ [pm/count]: Δ = picometres_per_count · 1e-12 m */
  uint32_t nanonewtons_per_unit;  /* force per command unit [nN] */
} hr_description_report;

/* Largest relative disagreement accepted between an exact resolution field and
 * its float32 field (float32 rounding is 6e-8; the check itself runs in float
 * on an 8-bit MCU). */
#define HR_EXACT_RESOLUTION_TOLERANCE 1e-6

/* The resolutions a host uses (rig/protocol.md, DESCRIPTION): Δ [m/count] is
 * picometres_per_count / 1e12 when given (the double nearest the decimal Δ),
 * else 1 / counts_per_m; a command unit [N] is nanonewtons_per_unit / 1e9 when
 * given, else newtons_per_unit. (On a target whose double is 32 bits these are
 * float precision; the host computes them in binary64.) */
double hr_metres_per_count(const hr_description_report* d);
double hr_newtons_per_unit(const hr_description_report* d);

/* CRC-16/CCITT-FALSE of n bytes. */
uint16_t hr_crc16(const uint8_t* data, size_t n);

/* Encoders validate the fields (same rules as the decoders) and write exactly
 * HR_REPORT_SIZE bytes to out only on HR_OK. */
hr_reason hr_encode_state(const hr_state_report* in, uint8_t out[HR_REPORT_SIZE]);
hr_reason hr_encode_command(const hr_command_report* in, uint8_t out[HR_REPORT_SIZE]);
hr_reason hr_encode_description(const hr_description_report* in, uint8_t out[HR_REPORT_SIZE]);

/* Decoders read len bytes of buf (buf may be NULL when len is 0) and fill out
 * only on HR_OK. They never read past len. */
hr_reason hr_decode_state(const uint8_t* buf, size_t len, hr_state_report* out);
hr_reason hr_decode_command(const uint8_t* buf, size_t len, hr_command_report* out);
hr_reason hr_decode_description(const uint8_t* buf, size_t len, hr_description_report* out);

/* ---- receivers: decode + sequence check + counting ---------------------- */
typedef struct hr_counters {
  uint32_t received;                  /* buffers handed to the receiver */
  uint32_t accepted;                  /* decoded, in order */
  uint32_t rejected[HR_REASON_COUNT]; /* by reason (index HR_OK unused) */
  uint32_t rejected_total;
  uint32_t lost;                      /* sequence numbers skipped (never received) */
} hr_counters;

typedef struct hr_rx {
  hr_counters counters;
  uint32_t last_sequence;
  int have_last;
} hr_rx;

void hr_rx_init(hr_rx* rx);

/* Sequence rule (serial-number arithmetic, RFC 1982 with 32-bit wrap):
 * d = (int32)(seq - last): d == 0 duplicate, d < 0 out of order, d > 0
 * accepted with d - 1 reports counted lost. The first report is accepted. */
hr_reason hr_rx_state(hr_rx* rx, const uint8_t* buf, size_t len, hr_state_report* out);
hr_reason hr_rx_command(hr_rx* rx, const uint8_t* buf, size_t len, hr_command_report* out);

#ifdef __cplusplus
}
#endif

#endif /* HAPTICRIG_PROTOCOL_H_ */
