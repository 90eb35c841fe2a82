/*
 * The reference firmware's portable logic: protocol handling, force clamp,
 * emergency stop and the device-side watchdog. No hardware access; the MCU
 * build (rig/firmware/rp2040/) calls it from its 1 kHz tick and its USB
 * callbacks, and the host tests and the emulated hidraw device call it
 * directly.
 *
 * One tick of the firmware, every report period (1 ms at full speed):
 *
 *   now_us  = hal time;  counts = hal encoder
 *   u       = hr_fw_update_output(fw, now_us, estop)   -> hal force output
 *   report  = hr_fw_make_state(fw, now_us, counts, ...) -> USB IN endpoint
 *
 * and on each COMMAND report from the host: hr_fw_on_command(fw, buf, len, now_us).
 *
 * Output rule, u in command units (1 unit = description.newtons_per_unit N):
 *
 *   u = 0                                 if no valid command yet, the last command
 *                                         had ENABLE clear, e-stop is active, or the
 *                                         watchdog has tripped;
 *   u = clamp(F_cmd, -max, +max)          otherwise, max = description.max_force_units.
 *
 * Watchdog: once enabled, if now_us - t_last_valid_command > watchdog_timeout_ms
 * (from that command) the watchdog trips: force is zero and the STATE reports
 * carry HR_STATUS_WATCHDOG_TRIPPED until the next valid command re-arms it.
 * Invalid commands (any decoder reason, duplicates, out of order) are counted in
 * command_rx and change nothing, so they cannot keep the watchdog alive.
 */
#ifndef HAPTICRIG_FIRMWARE_H_
#define HAPTICRIG_FIRMWARE_H_

#include <stddef.h>
#include <stdint.h>

#include "hapticrig_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct hr_fw {
  hr_description_report description; /* what the DESCRIPTION feature report says */
  hr_rx command_rx;                   /* counts every COMMAND buffer received */
  uint32_t states_sent;               /* STATE reports produced */
  uint32_t next_state_sequence;
  uint32_t last_host_sequence;        /* echoed in STATE (0 before any command) */
  int have_command;
  uint64_t last_command_us;
  uint16_t watchdog_timeout_ms;
  int16_t requested_units;            /* force of the last valid command */
  int enabled;                        /* ENABLE flag of the last valid command */
  int watchdog_tripped;
  int saturated;
  int estop;
  int16_t output_units;               /* result of the last hr_fw_update_output */
} hr_fw;

/* Starts disabled, force zero, sequence 0. The description must be valid
 * (hr_encode_description returns HR_OK); otherwise returns its reason and the
 * firmware must not start. */
hr_reason hr_fw_init(hr_fw* fw, const hr_description_report* description);

/* Handles one COMMAND buffer received at now_us [µs]. Returns the receiver's
 * reason; only HR_OK changes the commanded state. */
hr_reason hr_fw_on_command(hr_fw* fw, const uint8_t* buf, size_t len, uint64_t now_us);

/* Applies watchdog, e-stop, enable and clamp at now_us; returns the force to
 * drive [command units] and remembers it in output_units. */
int16_t hr_fw_update_output(hr_fw* fw, uint64_t now_us, int estop_active);

/* STATE report for an encoder sample taken at sample_time_us. The status bits
 * describe the last hr_fw_update_output. measured_valid != 0 marks
 * measured_units as a measurement. */
hr_reason hr_fw_make_state(hr_fw* fw, uint64_t sample_time_us, int32_t encoder_counts,
                           int measured_valid, int32_t measured_units,
                           uint8_t out[HR_REPORT_SIZE]);

/* DESCRIPTION feature report. */
hr_reason hr_fw_make_description(const hr_fw* fw, uint8_t out[HR_REPORT_SIZE]);

#ifdef __cplusplus
}
#endif

#endif /* HAPTICRIG_FIRMWARE_H_ */
