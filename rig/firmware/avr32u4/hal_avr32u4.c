/* hapticrig_hal.h for an ATmega32u4 board at 16 MHz (Arduino Leonardo, Micro,
 * Pro Micro). Pins (Arduino names in brackets):
 *
 *   encoder A   PD1 / INT1  [D2]     any-edge interrupt, x4 decoding
 *   encoder B   PD0 / INT0  [D3]     any-edge interrupt
 *   PWM         PB5 / OC1A  [D9]     Timer1 fast PWM, TOP = ICR1 = 799: 20 kHz, 800 steps
 *   DIR         PB4         [D8]     high = positive force
 *   DIR_N       PB6         [D10]    inverse of DIR (a TB6612's second input)
 *   e-stop      PD4         [D4]     input, pull-up; an open normally-closed loop
 *                                    (pin high) is the stop
 *   tick/time   Timer0 CTC, 16 MHz / 64 / 250 = 1 kHz; 4 us resolution
 *
 * Force: duty = |u| * PWM_TOP / max_force_units (rounded), direction from the
 * sign; full duty is the amplifier's full scale = max force. */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal_avr32u4.h"
#include "hapticrig_hal.h"

static volatile int32_t g_counts;
static volatile uint8_t g_ab;          /* last A/B levels: (A << 1) | B */
static volatile uint64_t g_tick_us;    /* time of the last 1 ms tick [us] */
static uint16_t g_max_force_units = 1; /* set by hr_avr_hal_set_full_scale */

/* Quadrature x4, index (old << 2) | new with levels (A << 1) | B: the sequence
 * 00 -> 01 -> 11 -> 10 counts up; no change is 0. Both levels changed (2:
 * two edges came while interrupts were held off, e.g. by the USB interrupt
 * copying a packet) is taken as two steps in the direction of the last step:
 * the handle cannot reverse within the ~50 us such a window lasts. */
#define QUAD_DOUBLE 2
static const int8_t kQuadrature[16] = {0, +1, -1, QUAD_DOUBLE, -1, 0, QUAD_DOUBLE, +1,
                                       +1, QUAD_DOUBLE, 0, -1, QUAD_DOUBLE, -1, +1, 0};
static int8_t g_last_step = +1;

static inline uint8_t read_ab(void) {
  const uint8_t pins = PIND;
  return (uint8_t)((((pins >> PIND1) & 1u) << 1) | ((pins >> PIND0) & 1u));
}

ISR(INT0_vect) {
  const uint8_t ab = read_ab();
  const int8_t step = kQuadrature[(uint8_t)(g_ab << 2) | ab];
  if (step == QUAD_DOUBLE) {
    g_counts += 2 * g_last_step;
  } else if (step != 0) {
    g_counts += step;
    g_last_step = step;
  }
  g_ab = ab;
}
ISR(INT1_vect, ISR_ALIASOF(INT0_vect));

void hr_avr_hal_set_full_scale(uint16_t max_force_units) {
  g_max_force_units = max_force_units ? max_force_units : 1u;
}

uint64_t hr_avr_hal_tick(void) { return g_tick_us += 1000u; /* an add, not a 64-bit multiply */ }

void hr_hal_init(void) {
  /* Amplifier first, at zero: PWM low, DIR defined. */
  PORTB &= (uint8_t) ~((1 << PB5) | (1 << PB4));
  PORTB |= (1 << PB6);
  DDRB |= (1 << DDB5) | (1 << DDB4) | (1 << DDB6);
  ICR1 = HR_AVR_PWM_TOP;
  OCR1A = 0;
  TCCR1A = (1 << COM1A1) | (1 << WGM11);             /* non-inverting on OC1A */
  TCCR1B = (1 << WGM13) | (1 << WGM12) | (1 << CS10); /* mode 14, no prescaler */
  /* Encoder: inputs with pull-ups (open-collector encoders), any-edge INT0/INT1. */
  DDRD &= (uint8_t) ~((1 << DDD0) | (1 << DDD1) | (1 << DDD4));
  PORTD |= (1 << PD0) | (1 << PD1) | (1 << PD4);
  g_ab = read_ab();
  EICRA = (1 << ISC10) | (1 << ISC00);
  EIFR = (1 << INTF1) | (1 << INTF0);
  EIMSK = (1 << INT1) | (1 << INT0);
  /* 1 kHz tick. */
  TCCR0A = (1 << WGM01);
  OCR0A = 249;
  TCNT0 = 0;
  TIFR0 = (1 << OCF0A);
  TIMSK0 = (1 << OCIE0A);
  TCCR0B = (1 << CS01) | (1 << CS00); /* /64: 4 us per count */
}

uint64_t hr_hal_time_us(void) {
  const uint8_t sreg = SREG;
  cli();
  uint64_t t = g_tick_us;
  const uint8_t count = TCNT0;
  if ((TIFR0 & (1 << OCF0A)) && count < 125u) t += 1000u; /* wrapped, ISR not run yet */
  SREG = sreg;
  return t + (uint16_t)(count * 4u);
}

int32_t hr_hal_encoder_count(void) {
  const uint8_t sreg = SREG;
  cli();
  const int32_t c = g_counts;
  SREG = sreg;
  return c;
}

void hr_hal_force_write(int16_t units) {
  /* The division (a ~1000-cycle library call) only when the force changes:
   * the tick rewrites the same force every 1 ms. */
  static int16_t last_units = 0;
  static uint16_t last_duty = 0;
  if (units != last_units) {
    const uint16_t magnitude = (uint16_t)(units < 0 ? -(int32_t)units : units);
    uint32_t d = ((uint32_t)magnitude * HR_AVR_PWM_TOP + g_max_force_units / 2u) /
                 g_max_force_units;
    last_duty = (uint16_t)(d > HR_AVR_PWM_TOP ? HR_AVR_PWM_TOP : d);
    last_units = units;
  }
  const uint16_t duty = last_duty;
  if (units >= 0) {
    PORTB = (uint8_t)((PORTB | (1 << PB4)) & ~(1 << PB6));
  } else {
    PORTB = (uint8_t)((PORTB & ~(1 << PB4)) | (1 << PB6));
  }
  OCR1A = (uint16_t)duty;
}

int hr_hal_estop_active(void) { return (PIND & (1 << PIND4)) != 0; }

int hr_hal_measured_force(int32_t* units) {
  (void)units;
  return 0; /* no current sense on this board */
}
