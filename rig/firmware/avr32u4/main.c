/* hapticrig rig firmware for the ATmega32u4 at 16 MHz (Arduino Leonardo,
 * Micro, Pro Micro): the HID rig of rig/protocol.md on 1209:4852.
 *
 * All decisions (command validation, sequence numbers, enable, clamp, e-stop
 * and the watchdog) are made by the portable logic in ../src/hapticrig_firmware.c,
 * the same C the host tests and the RP2040 firmware use; this file is glue:
 *
 *   COMMAND on the OUT endpoint: the USB_COM ISR copies it (with its arrival
 *       time) into a 2-slot queue; the main loop runs hr_fw_on_command(t) and,
 *       if valid, u = hr_fw_update_output(t) -> PWM at once;
 *   every 1 ms: the TIMER0_COMPA ISR samples time and encoder; the main loop
 *       (PF0 [A5] high meanwhile) runs u = hr_fw_update_output(t) -> PWM (the
 *       watchdog acts here: force zero within 1 ms of the timeout) and, if the
 *       host read the previous report, STATE(t, counts) -> IN endpoint
 *   DESCRIPTION: GET_REPORT(feature, 3) on endpoint 0.
 *
 * Between interrupts the CPU sleeps (idle mode). Board constants are set at
 * build time (CMake cache variables, see CMakeLists.txt). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/power.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stddef.h>
#include <string.h>

#include "hal_avr32u4.h"
#include "hapticrig_firmware.h"
#include "hapticrig_hal.h"
#include "usb_hid.h"

/* The board's resolutions, exactly: Δ [pm/count] and one command unit [nN].
 * The float32 fields of the DESCRIPTION are derived from them. */
#ifndef HR_AVR_PICOMETRES_PER_COUNT
#define HR_AVR_PICOMETRES_PER_COUNT 25000000UL /* 25 µm: 40000 counts/m */
#endif
#ifndef HR_AVR_NANONEWTONS_PER_UNIT
#define HR_AVR_NANONEWTONS_PER_UNIT 1000000UL /* 1 mN */
#endif
#ifndef HR_AVR_MAX_FORCE_UNITS
#define HR_AVR_MAX_FORCE_UNITS 8000u
#endif
#ifndef HR_AVR_SERIAL
#define HR_AVR_SERIAL "AVR32U4-0001"
#endif
#define HR_AVR_REPORT_PERIOD_US 1000u

/* The firmware state; global (not static) so a debugger or the simulator
 * harness (tests/avr) can find it by name in the ELF. */
hr_fw g_fw;

/* Where the harness finds fields of g_fw (AVR layout: no padding, 2-byte int).
 * 9 bytes of flash. */
const uint8_t hr_avr_fw_layout[] PROGMEM __attribute__((used)) = {
    (uint8_t)sizeof(hr_fw),
    (uint8_t)offsetof(hr_fw, command_rx),
    (uint8_t)offsetof(hr_fw, last_host_sequence),
    (uint8_t)offsetof(hr_fw, requested_units),
    (uint8_t)offsetof(hr_fw, enabled),
    (uint8_t)offsetof(hr_fw, watchdog_tripped),
    (uint8_t)offsetof(hr_fw, output_units),
    (uint8_t)offsetof(hr_fw, next_state_sequence),
    (uint8_t)sizeof(int),
};

static void apply_output(uint64_t now_us) {
  hr_hal_force_write(hr_fw_update_output(&g_fw, now_us, hr_hal_estop_active()));
}

/* Interrupt -> main loop hand-over. The ISRs only copy: every decision (and
 * the CRC work) runs in the main loop with interrupts enabled, so encoder
 * edges are never held off by more than the longest copy (a 64-byte OUT
 * packet, ~35 us). */
#define HR_AVR_COMMAND_SLOTS 2u
static uint8_t g_command[HR_AVR_COMMAND_SLOTS][HR_REPORT_SIZE];
static uint8_t g_command_len[HR_AVR_COMMAND_SLOTS];
static uint64_t g_command_us[HR_AVR_COMMAND_SLOTS];
static volatile uint8_t g_command_head, g_command_count;
static volatile uint8_t g_tick_pending;
static uint64_t g_tick_us;
static int32_t g_tick_counts;
/* Ticks whose processing had not started when the next one came (the main
 * loop overran a period); for a debugger. */
volatile uint16_t g_tick_overruns;

/* USB_COM ISR: the free slot, if any, and its arrival time. */
static uint8_t* out_buffer(void) {
  if (g_command_count >= HR_AVR_COMMAND_SLOTS) return 0;
  return g_command[(uint8_t)((g_command_head + g_command_count) % HR_AVR_COMMAND_SLOTS)];
}

static void out_done(uint8_t n) {
  const uint8_t slot = (uint8_t)((g_command_head + g_command_count) % HR_AVR_COMMAND_SLOTS);
  g_command_len[slot] = n;
  g_command_us[slot] = hr_hal_time_us();
  ++g_command_count;
}

/* The DESCRIPTION never changes: encoded once at start, so GET_REPORT (in the
 * USB interrupt) is a copy, not a CRC that would hold off encoder edges. */
static uint8_t g_description[HR_REPORT_SIZE];

static uint8_t get_feature_report(uint8_t report_id, uint8_t out[HR_REPORT_SIZE]) {
  if (report_id != HR_REPORT_ID_DESCRIPTION) return 0;
  memcpy(out, g_description, HR_REPORT_SIZE);
  return 1;
}

static const hr_usb_callbacks kCallbacks = {out_buffer, out_done, get_feature_report};

ISR(TIMER0_COMPA_vect) {
  if (g_tick_pending) ++g_tick_overruns;
  g_tick_us = hr_avr_hal_tick();
  g_tick_counts = hr_hal_encoder_count();
  g_tick_pending = 1;
}

/* COMMAND: validated and applied at once (PWM updated before the next tick). */
static void process_commands(void) {
  while (g_command_count != 0) {
    /* The head slot is the main loop's until it is released: the ISR only
     * fills the slot after the queued ones. */
    const uint8_t slot = g_command_head;
    cli();
    const uint64_t t_us = g_command_us[slot];
    sei();
    if (hr_fw_on_command(&g_fw, g_command[slot], g_command_len[slot], t_us) == HR_OK) {
      apply_output(t_us);
    }
    cli();
    g_command_head = (uint8_t)((slot + 1u) % HR_AVR_COMMAND_SLOTS);
    --g_command_count;
    hr_usb_out_resume(); /* a packet held back for lack of room comes in now */
    sei();
  }
}

/* The 1 ms tick (PF0 [A5] is high while it runs): watchdog, e-stop and clamp
 * at the tick's time, then the STATE report of the encoder sampled at it. */
static void process_tick(void) {
  cli();
  const uint64_t t_us = g_tick_us;
  const int32_t counts = g_tick_counts;
  g_tick_pending = 0;
  sei();
  PORTF |= (1 << PF0);
  apply_output(t_us);
  if (hr_usb_in_ready()) { /* else the host is not polling: the watchdog keeps force safe */
    uint8_t report[HR_REPORT_SIZE];
    int32_t measured = 0;
    const int measured_valid = hr_hal_measured_force(&measured);
    if (hr_fw_make_state(&g_fw, t_us, counts, measured_valid, measured, report) == HR_OK) {
      hr_usb_send_in_report(report);
    }
  }
  PORTF &= (uint8_t) ~(1 << PF0);
}

int main(void) {
  MCUSR = 0;
  wdt_disable();
  clock_prescale_set(clock_div_1); /* 16 MHz (the fuses may leave CKDIV8 set) */
  DDRF |= (1 << DDF0);
  hr_description_report d;
  memset(&d, 0, sizeof d);
  d.report_period_us = HR_AVR_REPORT_PERIOD_US;
  d.picometres_per_count = HR_AVR_PICOMETRES_PER_COUNT;
  d.nanonewtons_per_unit = HR_AVR_NANONEWTONS_PER_UNIT;
  d.counts_per_m = 1e12f / (float)HR_AVR_PICOMETRES_PER_COUNT;
  d.newtons_per_unit = (float)HR_AVR_NANONEWTONS_PER_UNIT * 1e-9f;
  d.max_force_units = HR_AVR_MAX_FORCE_UNITS;
  strncpy(d.serial, HR_AVR_SERIAL, HR_SERIAL_LEN);
  d.firmware_major = 1;
  d.firmware_minor = 0;
  d.firmware_patch = 0;
  hr_avr_hal_set_full_scale(HR_AVR_MAX_FORCE_UNITS);
  if (hr_fw_init(&g_fw, &d) != HR_OK || hr_fw_make_description(&g_fw, g_description) != HR_OK) {
    hr_hal_init();
    hr_hal_force_write(0);
    for (;;) {
    } /* bad build constants: never drive the motor */
  }
  hr_hal_init();
  hr_usb_init(&kCallbacks, HR_AVR_SERIAL);
  set_sleep_mode(SLEEP_MODE_IDLE);
  sei();
  for (;;) {
    process_commands();
    if (g_tick_pending) process_tick();
    cli();
    if (g_command_count == 0 && !g_tick_pending) {
      sleep_enable();
      sei(); /* the instruction after SEI runs first: no wake-up is lost */
      sleep_cpu();
      sleep_disable();
    }
    sei();
  }
}
