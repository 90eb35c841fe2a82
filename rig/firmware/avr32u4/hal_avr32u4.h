/* The ATmega32u4 board's additions to hapticrig_hal.h (pins: hal_avr32u4.c). */
#ifndef HAPTICRIG_HAL_AVR32U4_H_
#define HAPTICRIG_HAL_AVR32U4_H_

#include <stdint.h>

/* Timer1 TOP: 16 MHz / (799 + 1) = 20 kHz PWM with 800 duty steps. */
#define HR_AVR_PWM_TOP 799u

/* Full duty corresponds to max_force_units (the description's clamp). */
void hr_avr_hal_set_full_scale(uint16_t max_force_units);
/* Counts one 1 ms tick (called from the Timer0 ISR); returns its time [us]. */
uint64_t hr_avr_hal_tick(void);

#endif /* HAPTICRIG_HAL_AVR32U4_H_ */
