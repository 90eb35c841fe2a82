/*
 * The firmware's hardware abstraction layer: everything the reference firmware
 * needs from the board, and nothing else. rig/firmware/rp2040/hal_rp2040.c
 * implements it for a Raspberry Pi RP2040 (quadrature encoder on PIO, PWM +
 * direction to the motor amplifier, e-stop on a GPIO). Porting the firmware to
 * another MCU means writing these six functions and the USB glue.
 */
#ifndef HAPTICRIG_HAL_H_
#define HAPTICRIG_HAL_H_

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Sets up clocks, encoder, PWM and GPIOs; the amplifier starts at zero force. */
void hr_hal_init(void);
/* Monotonic microseconds since boot. */
uint64_t hr_hal_time_us(void);
/* Signed quadrature count since boot (x4 decoding). */
int32_t hr_hal_encoder_count(void);
/* Drives the amplifier: units in [-max_force_units, max_force_units]. */
void hr_hal_force_write(int16_t units);
/* Nonzero while the emergency-stop input is asserted (normally closed loop open). */
int hr_hal_estop_active(void);
/* Measured force in command units, if the board has a current sense; returns
 * nonzero and fills *units when a measurement is available. */
int hr_hal_measured_force(int32_t* units);

#ifdef __cplusplus
}
#endif

#endif /* HAPTICRIG_HAL_H_ */
