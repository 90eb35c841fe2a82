/* Portable firmware logic; see hapticrig_firmware.h for the rules. */
#include "hapticrig_firmware.h"

#include <string.h>

hr_reason hr_fw_init(hr_fw* fw, const hr_description_report* description) {
  uint8_t scratch[HR_REPORT_SIZE];
  hr_reason r = hr_encode_description(description, scratch);
  memset(fw, 0, sizeof *fw);
  if (r != HR_OK) return r;
  fw->description = *description;
  hr_rx_init(&fw->command_rx);
  fw->watchdog_timeout_ms = HR_WATCHDOG_MS_MIN;
  return HR_OK;
}

hr_reason hr_fw_on_command(hr_fw* fw, const uint8_t* buf, size_t len, uint64_t now_us) {
  hr_command_report c;
  hr_reason r = hr_rx_command(&fw->command_rx, buf, len, &c);
  if (r != HR_OK) return r;
  fw->have_command = 1;
  fw->last_command_us = now_us;
  fw->last_host_sequence = c.host_sequence;
  fw->watchdog_timeout_ms = c.watchdog_timeout_ms;
  fw->requested_units = c.force_units;
  fw->enabled = (c.flags & HR_COMMAND_ENABLE) != 0u;
  fw->watchdog_tripped = 0; /* a valid command re-arms the watchdog */
  return HR_OK;
}

int16_t hr_fw_update_output(hr_fw* fw, uint64_t now_us, int estop_active) {
  fw->estop = estop_active != 0;
  fw->saturated = 0;
  if (fw->have_command && fw->enabled && !fw->watchdog_tripped) {
    uint64_t elapsed_us = now_us >= fw->last_command_us ? now_us - fw->last_command_us : 0u;
    /* 32-bit product (<= 65535000): a 64-bit multiply is a library call on an 8-bit MCU. */
    if (elapsed_us > (uint64_t)((uint32_t)fw->watchdog_timeout_ms * 1000u)) fw->watchdog_tripped = 1;
  }
  int16_t u = 0;
  if (fw->have_command && fw->enabled && !fw->watchdog_tripped && !fw->estop) {
    int32_t max = (int32_t)fw->description.max_force_units;
    int32_t req = fw->requested_units;
    if (req > max) {
      req = max;
      fw->saturated = 1;
    } else if (req < -max) {
      req = -max;
      fw->saturated = 1;
    }
    u = (int16_t)req;
  }
  fw->output_units = u;
  return u;
}

hr_reason hr_fw_make_state(hr_fw* fw, uint64_t sample_time_us, int32_t encoder_counts,
                           int measured_valid, int32_t measured_units,
                           uint8_t out[HR_REPORT_SIZE]) {
  hr_state_report s;
  s.status = 0;
  if (fw->watchdog_tripped) s.status |= HR_STATUS_WATCHDOG_TRIPPED;
  if (fw->saturated) s.status |= HR_STATUS_FORCE_SATURATED;
  if (fw->estop) s.status |= HR_STATUS_EMERGENCY_STOP;
  if (fw->have_command && fw->enabled && !fw->watchdog_tripped && !fw->estop) {
    s.status |= HR_STATUS_FORCE_ENABLED;
  }
  if (measured_valid) s.status |= HR_STATUS_MEASURED_FORCE_VALID;
  s.sequence = fw->next_state_sequence;
  s.echoed_host_sequence = fw->last_host_sequence;
  s.timestamp_us = sample_time_us;
  s.encoder_counts = encoder_counts;
  s.measured_force_units = measured_valid ? measured_units : 0;
  hr_reason r = hr_encode_state(&s, out);
  if (r == HR_OK) {
    ++fw->next_state_sequence;
    ++fw->states_sent;
  }
  return r;
}

hr_reason hr_fw_make_description(const hr_fw* fw, uint8_t out[HR_REPORT_SIZE]) {
  return hr_encode_description(&fw->description, out);
}
