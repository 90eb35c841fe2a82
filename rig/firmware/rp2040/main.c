/* Reference firmware main loop for the RP2040 (Pico SDK + TinyUSB).
 *
 * Core 0 runs the USB stack and a 1 kHz tick (a repeating hardware timer sets
 * a flag; the tick itself runs in thread context so it may call TinyUSB):
 *   encoder -> hr_fw_update_output -> amplifier -> STATE report.
 * COMMAND reports arrive in tud_hid_set_report_cb; the DESCRIPTION feature
 * report is answered from tud_hid_get_report_cb. All decisions are made by the
 * portable logic in ../src/hapticrig_firmware.c, unit-tested on the host. */
#include <string.h>

#include "hapticrig_firmware.h"
#include "hapticrig_hal.h"
#include "pico/stdlib.h"
#include "pico/unique_id.h"
#include "tusb.h"

/* Board constants of the reference rig: 2048-line encoder (x4 = 8192 counts/rev)
 * on a 10 mm capstan -> Δ = 2 pi 0.010 m / 8192 = 7.669904 µm per count
 * (130379.7 counts/m), to the picometre; 1 command unit = 1 mN; the amplifier
 * is limited to 5 N. */
#define RIG_PICOMETRES_PER_COUNT 7669904u
#define RIG_NANONEWTONS_PER_UNIT 1000000u
#define RIG_MAX_FORCE_UNITS 5000u

static hr_fw g_fw;
static volatile bool g_tick_due = false;

static bool on_tick_timer(repeating_timer_t* timer) {
  (void)timer;
  g_tick_due = true;
  return true;
}

static void rig_tick(void) {
  uint64_t now_us = hr_hal_time_us();
  int32_t counts = hr_hal_encoder_count();
  int16_t units = hr_fw_update_output(&g_fw, now_us, hr_hal_estop_active());
  hr_hal_force_write(units);
  int32_t measured = 0;
  int measured_valid = hr_hal_measured_force(&measured);
  uint8_t report[HR_REPORT_SIZE];
  if (!tud_hid_ready()) return; /* host not polling: the watchdog keeps force safe */
  if (hr_fw_make_state(&g_fw, now_us, counts, measured_valid, measured, report) == HR_OK) {
    /* TinyUSB prepends the report ID byte itself. */
    tud_hid_report(HR_REPORT_ID_STATE, report + 1, HR_REPORT_SIZE - 1);
  }
}

int main(void) {
  hr_hal_init();
  hr_description_report d;
  memset(&d, 0, sizeof d);
  d.report_period_us = 1000;
  d.picometres_per_count = RIG_PICOMETRES_PER_COUNT;
  d.nanonewtons_per_unit = RIG_NANONEWTONS_PER_UNIT;
  d.counts_per_m = (float)(1e12 / RIG_PICOMETRES_PER_COUNT);
  d.newtons_per_unit = (float)(RIG_NANONEWTONS_PER_UNIT * 1e-9);
  d.max_force_units = RIG_MAX_FORCE_UNITS;
  char id[2 * PICO_UNIQUE_BOARD_ID_SIZE_BYTES + 1];
  pico_get_unique_board_id_string(id, sizeof id);
  strncpy(d.serial, id, HR_SERIAL_LEN);
  d.serial[HR_SERIAL_LEN] = '\0';
  d.firmware_major = 1;
  d.firmware_minor = 0;
  d.firmware_patch = 0;
  if (hr_fw_init(&g_fw, &d) != HR_OK) {
    hr_hal_force_write(0);
    for (;;) tight_loop_contents(); /* bad build constants: never drive the motor */
  }
  tusb_init();
  repeating_timer_t timer;
  add_repeating_timer_us(-(int64_t)d.report_period_us, on_tick_timer, NULL, &timer);
  for (;;) {
    tud_task();
    if (g_tick_due) {
      g_tick_due = false;
      rig_tick();
    }
  }
}

/* Host -> device. On the interrupt OUT endpoint TinyUSB passes report_id 0
 * and the raw report (ID byte first); on a SET_REPORT control request it
 * passes the ID separately and the data without it. */
void tud_hid_set_report_cb(uint8_t instance, uint8_t report_id, hid_report_type_t report_type,
                           uint8_t const* buffer, uint16_t bufsize) {
  (void)instance;
  if (report_type != HID_REPORT_TYPE_OUTPUT && report_type != HID_REPORT_TYPE_INVALID) return;
  uint64_t now_us = hr_hal_time_us();
  if (report_id == 0) {
    hr_fw_on_command(&g_fw, buffer, bufsize, now_us);
    return;
  }
  uint8_t frame[HR_REPORT_SIZE + 1];
  size_t n = bufsize < HR_REPORT_SIZE ? bufsize : HR_REPORT_SIZE;
  frame[0] = report_id;
  memcpy(frame + 1, buffer, n);
  hr_fw_on_command(&g_fw, frame, n + 1, now_us);
}

/* Feature report (HIDIOCGFEATURE / hid_get_feature_report on the host). */
uint16_t tud_hid_get_report_cb(uint8_t instance, uint8_t report_id, hid_report_type_t report_type,
                               uint8_t* buffer, uint16_t reqlen) {
  (void)instance;
  if (report_type != HID_REPORT_TYPE_FEATURE || report_id != HR_REPORT_ID_DESCRIPTION) return 0;
  uint8_t report[HR_REPORT_SIZE];
  if (hr_fw_make_description(&g_fw, report) != HR_OK || reqlen < HR_REPORT_SIZE - 1) return 0;
  memcpy(buffer, report + 1, HR_REPORT_SIZE - 1);
  return HR_REPORT_SIZE - 1;
}
