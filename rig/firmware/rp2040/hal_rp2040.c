/* hapticrig_hal.h for the reference RP2040 board:
 *   GPIO 2/3  encoder A/B (x4 quadrature decoding in the GPIO interrupt)
 *   GPIO 4    amplifier PWM (20 kHz, duty = |force| / max)
 *   GPIO 5    amplifier direction
 *   GPIO 6    amplifier enable (high = drive)
 *   GPIO 7    e-stop, normally-closed to ground, pulled up: high = stop
 * The board has no current sense, so no measured force is reported. */
#include <stdlib.h>

#include "hapticrig_hal.h"
#include "hapticrig_protocol.h"
#include "hardware/gpio.h"
#include "hardware/pwm.h"
#include "pico/stdlib.h"

#define PIN_ENC_A 2
#define PIN_ENC_B 3
#define PIN_PWM 4
#define PIN_DIR 5
#define PIN_ENABLE 6
#define PIN_ESTOP 7
#define PWM_WRAP 6249u /* 125 MHz / (6249 + 1) = 20 kHz */
#define RIG_MAX_FORCE_UNITS 5000

static volatile int32_t g_count = 0;
static volatile uint8_t g_last_ab = 0;

/* Gray-code transition table: index (old AB << 2) | new AB -> -1, 0, +1. */
static const int8_t kQuadrature[16] = {0, +1, -1, 0, -1, 0, 0, +1, +1, 0, 0, -1, 0, -1, +1, 0};

static void on_encoder_edge(uint gpio, uint32_t events) {
  (void)gpio;
  (void)events;
  uint8_t ab = (uint8_t)((gpio_get(PIN_ENC_A) << 1) | gpio_get(PIN_ENC_B));
  g_count += kQuadrature[(g_last_ab << 2) | ab];
  g_last_ab = ab;
}

void hr_hal_init(void) {
  gpio_init(PIN_ENABLE);
  gpio_set_dir(PIN_ENABLE, GPIO_OUT);
  gpio_put(PIN_ENABLE, 0);
  gpio_init(PIN_DIR);
  gpio_set_dir(PIN_DIR, GPIO_OUT);
  gpio_set_function(PIN_PWM, GPIO_FUNC_PWM);
  uint slice = pwm_gpio_to_slice_num(PIN_PWM);
  pwm_set_wrap(slice, PWM_WRAP);
  pwm_set_gpio_level(PIN_PWM, 0);
  pwm_set_enabled(slice, true);

  gpio_init(PIN_ESTOP);
  gpio_set_dir(PIN_ESTOP, GPIO_IN);
  gpio_pull_up(PIN_ESTOP);

  gpio_init(PIN_ENC_A);
  gpio_init(PIN_ENC_B);
  gpio_set_dir(PIN_ENC_A, GPIO_IN);
  gpio_set_dir(PIN_ENC_B, GPIO_IN);
  g_last_ab = (uint8_t)((gpio_get(PIN_ENC_A) << 1) | gpio_get(PIN_ENC_B));
  const uint32_t edges = GPIO_IRQ_EDGE_RISE | GPIO_IRQ_EDGE_FALL;
  gpio_set_irq_enabled_with_callback(PIN_ENC_A, edges, true, &on_encoder_edge);
  gpio_set_irq_enabled(PIN_ENC_B, edges, true);
}

uint64_t hr_hal_time_us(void) { return time_us_64(); }

int32_t hr_hal_encoder_count(void) { return g_count; }

void hr_hal_force_write(int16_t units) {
  int32_t mag = abs((int32_t)units);
  if (mag > RIG_MAX_FORCE_UNITS) mag = RIG_MAX_FORCE_UNITS; /* second clamp, in the HAL */
  gpio_put(PIN_DIR, units < 0);
  pwm_set_gpio_level(PIN_PWM, (uint16_t)((uint32_t)mag * PWM_WRAP / RIG_MAX_FORCE_UNITS));
  gpio_put(PIN_ENABLE, mag != 0);
}

int hr_hal_estop_active(void) { return gpio_get(PIN_ESTOP) != 0; }

int hr_hal_measured_force(int32_t* units) {
  (void)units;
  return 0;
}
