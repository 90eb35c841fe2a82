/*
 * A small USB device stack for the ATmega32u4's USB controller: one HID
 * interface (1209:4852) with an interrupt IN endpoint (STATE reports) and an
 * interrupt OUT endpoint (COMMAND reports), both 64 bytes, polled every 1 ms
 * frame; the DESCRIPTION report is the interface's feature report (GET_REPORT
 * on endpoint 0). Endpoint 0 and the OUT endpoint are served in the USB
 * interrupts (USB_GEN, USB_COM), which save and restore the endpoint
 * selection (UENUM); the IN endpoint is written from the main loop.
 *
 * Endpoint 0 answers the standard requests a host makes while enumerating
 * (GET_DESCRIPTOR device / configuration / string / HID report, SET_ADDRESS,
 * SET_CONFIGURATION, GET_CONFIGURATION, GET_STATUS) and the HID class
 * requests GET_REPORT (feature, DESCRIPTION) and SET_IDLE; anything else is
 * stalled. Every descriptor fits one 64-byte control packet.
 */
#ifndef HAPTICRIG_AVR_USB_HID_H_
#define HAPTICRIG_AVR_USB_HID_H_

#include <stdint.h>

#include "hapticrig_protocol.h"

#define HR_AVR_EP_IN (HR_USB_EP_STATE_IN & 0x0Fu)     /* interrupt IN 0x81: STATE */
#define HR_AVR_EP_OUT (HR_USB_EP_COMMAND_OUT & 0x0Fu) /* interrupt OUT 0x02: COMMAND */

/* What the stack calls back, in interrupt context. */
typedef struct hr_usb_callbacks {
  /* Where the next OUT report goes (HR_REPORT_SIZE bytes), or 0 if there is
   * no room now: the packet then stays in the endpoint (the host is NAKed)
   * until hr_usb_out_resume. */
  uint8_t* (*out_buffer)(void);
  /* The buffer from out_buffer now holds a report of n bytes (report ID first). */
  void (*out_done)(uint8_t n);
  /* Fill the DESCRIPTION feature report; returns 0 if there is none. */
  uint8_t (*get_feature_report)(uint8_t report_id, uint8_t out[HR_REPORT_SIZE]);
} hr_usb_callbacks;

/* Starts the USB PLL and pads and attaches to the bus (16 MHz crystal).
 * serial: the iSerialNumber string, ASCII, at most HR_SERIAL_LEN bytes. */
void hr_usb_init(const hr_usb_callbacks* callbacks, const char* serial);
/* Nonzero once the host has set configuration 1. */
uint8_t hr_usb_configured(void);
/* The caller can take OUT reports again: delivers a packet held back by a
 * refused on_out_report. Call with interrupts disabled. */
void hr_usb_out_resume(void);
/* Nonzero if the IN endpoint's bank is free (the host read the last report). */
uint8_t hr_usb_in_ready(void);
/* Queues one 64-byte report on the IN endpoint if its bank is free (the host
 * read the previous one); returns 1 if queued, 0 if the bank is busy or the
 * device is not configured (the report is then dropped by the caller: the
 * host is not polling). Main loop only (not reentrant). */
uint8_t hr_usb_send_in_report(const uint8_t report[HR_REPORT_SIZE]);

#endif /* HAPTICRIG_AVR_USB_HID_H_ */
