/* USB HID device stack for the ATmega32u4; see usb_hid.h. Register usage
 * follows the ATmega16U4/32U4 datasheet (Atmel 7766), chapters 21-22. */
#include "usb_hid.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <string.h>

/* ---- descriptors (flash) ------------------------------------------------ */
/* HR_AVR_USB_VENDOR (CMake HAPTICRIG_AVR_USB_CLASS=vendor): the vendor-class
 * rig of rig/protocol.md (1209:4853, libusb, usb://): one vendor interface
 * with the same two interrupt endpoints, and the DESCRIPTION as the vendor
 * control request GET_DESCRIPTION (bmRequestType 0xC1, bRequest 0x01)
 * instead of the HID feature report. Everything else is shared. */
#ifndef HR_AVR_USB_VENDOR
#define HR_AVR_USB_VENDOR 0
#endif
#if HR_AVR_USB_VENDOR
#define HR_AVR_PID HR_USB_PID_VENDOR
#else
#define HR_AVR_PID HR_USB_PID_HID
#endif
#define EP0_SIZE 64u
#define LE16(v) (uint8_t)((v)&0xFFu), (uint8_t)((v) >> 8)

static const uint8_t device_descriptor[18] PROGMEM = {
    18, 1,             /* bLength, DEVICE */
    LE16(0x0200),      /* bcdUSB 2.0 */
    0, 0, 0,           /* class in the interface */
    EP0_SIZE,          /* bMaxPacketSize0 */
    LE16(HR_USB_VID), LE16(HR_AVR_PID),
    LE16(0x0100),      /* bcdDevice 1.00 */
    1, 2, 3,           /* iManufacturer, iProduct, iSerialNumber */
    1                  /* bNumConfigurations */
};

#if HR_AVR_USB_VENDOR
#define CONFIG_TOTAL 32u
#else
#define CONFIG_TOTAL 41u
#endif
static const uint8_t configuration_descriptor[CONFIG_TOTAL] PROGMEM = {
    9, 2, LE16(CONFIG_TOTAL), 1, 1, 0,
    0x80,              /* bus powered */
    50,                /* 100 mA: the MCU only; the motor has its own supply */
#if HR_AVR_USB_VENDOR
    /* interface 0: vendor class */
    9, 4, 0, 0, 2, 0xFF, 0, 0, 0,
#else
    /* interface 0: HID, no boot protocol */
    9, 4, 0, 0, 2, 3, 0, 0, 0,
    /* HID 1.11, one report descriptor */
    9, 0x21, LE16(0x0111), 0, 1, 0x22, LE16(HR_HID_REPORT_DESCRIPTOR_SIZE),
#endif
    /* endpoint 0x81 interrupt IN, 64 bytes, every frame */
    7, 5, 0x80 | HR_AVR_EP_IN, 3, LE16(HR_REPORT_SIZE), 1,
    /* endpoint 0x02 interrupt OUT, 64 bytes, every frame */
    7, 5, HR_AVR_EP_OUT, 3, LE16(HR_REPORT_SIZE), 1,
};

static const char manufacturer_string[] PROGMEM = "hapticrig";
#if HR_AVR_USB_VENDOR
static const char product_string[] PROGMEM = "haptic rig (ATmega32u4, vendor)";
#else
static const char product_string[] PROGMEM = "haptic rig (ATmega32u4)";
#endif

static const hr_usb_callbacks* g_callbacks;
static char g_serial[HR_SERIAL_LEN + 1];
static volatile uint8_t g_configuration;

/* ---- endpoint 0 helpers (UENUM = 0 selected) ---------------------------- */
static void ep0_stall(void) { UECONX |= (1 << STALLRQ) | (1 << EPEN); }

static void ep0_send_zlp(void) { UEINTX &= (uint8_t) ~(1 << TXINI); }

/* Data stage of a control read that fits one packet: n <= EP0_SIZE bytes
 * from flash (flash != 0) or RAM. */
static void ep0_send(const uint8_t* data, uint8_t n, uint8_t flash) {
  for (uint8_t i = 0; i < n; ++i) UEDATX = flash ? pgm_read_byte(data + i) : data[i];
  UEINTX &= (uint8_t) ~(1 << TXINI);
}

/* String descriptor (UTF-16LE of an ASCII string, at most 31 characters). */
static void ep0_send_string(const char* s, uint8_t flash, uint16_t max_len) {
  uint8_t d[EP0_SIZE];
  uint8_t n = 0;
  while (n < 31u) {
    const uint8_t c = flash ? pgm_read_byte(s + n) : (uint8_t)s[n];
    if (c == 0u) break;
    d[2u + 2u * n] = c;
    d[3u + 2u * n] = 0;
    ++n;
  }
  d[0] = (uint8_t)(2u + 2u * n);
  d[1] = 3; /* STRING */
  ep0_send(d, max_len < d[0] ? (uint8_t)max_len : d[0], 0);
}

static void configure_endpoint(uint8_t ep, uint8_t cfg0, uint8_t cfg1) {
  UENUM = ep;
  UECONX = (1 << EPEN);
  UECFG0X = cfg0;
  UECFG1X = cfg1;
}

static void configure_data_endpoints(void) {
  /* 64 bytes (EPSIZE 011), one bank, interrupt type (EPTYPE 11). */
  configure_endpoint(HR_AVR_EP_IN, (1 << EPTYPE1) | (1 << EPTYPE0) | (1 << EPDIR),
                     (1 << EPSIZE1) | (1 << EPSIZE0) | (1 << ALLOC));
  configure_endpoint(HR_AVR_EP_OUT, (1 << EPTYPE1) | (1 << EPTYPE0),
                     (1 << EPSIZE1) | (1 << EPSIZE0) | (1 << ALLOC));
  UEIENX = (1 << RXOUTE);
  UERST = (1 << HR_AVR_EP_IN) | (1 << HR_AVR_EP_OUT);
  UERST = 0;
  UENUM = 0;
}

static void handle_setup(void) {
  uint8_t s[8];
  for (uint8_t i = 0; i < 8u; ++i) s[i] = UEDATX;
  const uint8_t bm_request_type = s[0], b_request = s[1];
  const uint8_t value_lo = s[2], value_hi = s[3];
  const uint16_t length = (uint16_t)(s[6] | ((uint16_t)s[7] << 8));
  UEINTX &= (uint8_t) ~(1 << RXSTPI); /* acknowledge the SETUP: bank now ours */

  if (bm_request_type == 0x80 && b_request == 6) { /* GET_DESCRIPTOR (device) */
    const uint8_t* d = 0;
    uint8_t n = 0;
    if (value_hi == 1) {
      d = device_descriptor;
      n = sizeof device_descriptor;
    } else if (value_hi == 2) {
      d = configuration_descriptor;
      n = sizeof configuration_descriptor;
    } else if (value_hi == 3) {
      if (value_lo == 0) {
        static const uint8_t languages[4] PROGMEM = {4, 3, LE16(0x0409)};
        d = languages;
        n = sizeof languages;
      } else if (value_lo == 1) {
        ep0_send_string(manufacturer_string, 1, length);
        return;
      } else if (value_lo == 2) {
        ep0_send_string(product_string, 1, length);
        return;
      } else if (value_lo == 3) {
        ep0_send_string(g_serial, 0, length);
        return;
      }
    }
    if (d == 0) {
      ep0_stall();
      return;
    }
    ep0_send(d, length < n ? (uint8_t)length : n, 1);
    return;
  }
#if !HR_AVR_USB_VENDOR
  if (bm_request_type == 0x81 && b_request == 6 && value_hi == 0x22) { /* HID report descriptor */
    const uint8_t n = HR_HID_REPORT_DESCRIPTOR_SIZE;
    ep0_send(hr_hid_report_descriptor, length < n ? (uint8_t)length : n, 0);
    return;
  }
#endif
  if (bm_request_type == 0x00 && b_request == 5) { /* SET_ADDRESS */
    UDADDR = value_lo & 0x7Fu;
    ep0_send_zlp();
    while (!(UEINTX & (1 << TXINI))) {
    } /* the status stage is acknowledged at the old address */
    UDADDR |= (1 << ADDEN);
    return;
  }
  if (bm_request_type == 0x00 && b_request == 9) { /* SET_CONFIGURATION */
    if (value_lo > 1u) {
      ep0_stall();
      return;
    }
    g_configuration = value_lo;
    ep0_send_zlp();
    if (value_lo == 1u) configure_data_endpoints();
    return;
  }
  if (bm_request_type == 0x80 && b_request == 8) { /* GET_CONFIGURATION */
    const uint8_t c = g_configuration;
    ep0_send(&c, 1, 0);
    return;
  }
  if ((bm_request_type & 0x7Fu) <= 2u && (bm_request_type & 0x80u) && b_request == 0) {
    static const uint8_t status[2] = {0, 0}; /* GET_STATUS: bus powered, not halted */
    ep0_send(status, length < 2u ? (uint8_t)length : 2u, 0);
    return;
  }
#if HR_AVR_USB_VENDOR
  if (bm_request_type == 0xC1 && b_request == HR_USB_REQUEST_GET_DESCRIPTION) {
    uint8_t report[HR_REPORT_SIZE];
    if (g_callbacks->get_feature_report(HR_REPORT_ID_DESCRIPTION, report) == 0u) {
      ep0_stall();
      return;
    }
    ep0_send(report, length < HR_REPORT_SIZE ? (uint8_t)length : (uint8_t)HR_REPORT_SIZE, 0);
    return;
  }
#else
  if (bm_request_type == 0xA1 && b_request == 1 && value_hi == 3) { /* GET_REPORT feature */
    uint8_t report[HR_REPORT_SIZE];
    if (g_callbacks->get_feature_report(value_lo, report) == 0u) {
      ep0_stall();
      return;
    }
    ep0_send(report, length < HR_REPORT_SIZE ? (uint8_t)length : (uint8_t)HR_REPORT_SIZE, 0);
    return;
  }
  if (bm_request_type == 0x21 && b_request == 0x0A) { /* SET_IDLE */
    ep0_send_zlp();
    return;
  }
#endif
  ep0_stall();
}

/* With the OUT endpoint selected: reads a received packet into the caller's
 * buffer and releases the bank; if the caller has no room, masks the endpoint's
 * interrupt and leaves the packet (the host is NAKed) for hr_usb_out_resume. */
static void take_out_report(void) {
  if (!(UEINTX & (1 << RXOUTI))) return;
  uint8_t* buf = g_callbacks->out_buffer();
  if (buf == 0) {
    UEIENX = 0;
    return;
  }
  uint8_t n = UEBCLX;
  if (n > HR_REPORT_SIZE) n = HR_REPORT_SIZE;
  for (uint8_t i = 0; i < n; ++i) buf[i] = UEDATX; /* straight into the caller's slot */
  UEINTX &= (uint8_t) ~((1 << RXOUTI) | (1 << FIFOCON)); /* release the bank */
  UEIENX = (1 << RXOUTE);
  g_callbacks->out_done(n);
}

void hr_usb_out_resume(void) {
  if (!g_configuration) return;
  const uint8_t saved = UENUM;
  UENUM = HR_AVR_EP_OUT;
  if (UEIENX == 0) take_out_report();
  UENUM = saved;
}

/* Bus reset: endpoint 0 is configured again, the device is unconfigured. */
ISR(USB_GEN_vect) {
  const uint8_t flags = UDINT;
  UDINT = 0;
  if (flags & (1 << EORSTI)) {
    const uint8_t saved = UENUM; /* every ISR restores UENUM: the main loop may be mid-access */
    g_configuration = 0;
    configure_endpoint(0, 0, (1 << EPSIZE1) | (1 << EPSIZE0) | (1 << ALLOC));
    UEIENX = (1 << RXSTPE) | (1 << RXOUTE);
    UENUM = saved;
  }
}

/* Endpoint interrupts: a SETUP or the status stage on endpoint 0, a COMMAND
 * on the OUT endpoint. */
ISR(USB_COM_vect) {
  const uint8_t saved = UENUM;
  UENUM = 0;
  if (UEINTX & (1 << RXSTPI)) {
    handle_setup();
  } else if (UEINTX & (1 << RXOUTI)) {
    UEINTX &= (uint8_t) ~(1 << RXOUTI); /* status stage of a control read */
  }
  if (g_configuration) {
    UENUM = HR_AVR_EP_OUT;
    take_out_report();
  }
  UENUM = saved;
}

void hr_usb_init(const hr_usb_callbacks* callbacks, const char* serial) {
  g_callbacks = callbacks;
  strncpy(g_serial, serial, HR_SERIAL_LEN);
  g_serial[HR_SERIAL_LEN] = '\0';
  UHWCON = (1 << UVREGE);                     /* pad regulator */
  USBCON = (1 << USBE) | (1 << FRZCLK);       /* controller on, clock frozen */
  PLLCSR = (1 << PINDIV) | (1 << PLLE);       /* 16 MHz crystal / 2 -> PLL 48 MHz */
  while (!(PLLCSR & (1 << PLOCK))) {
  }
  USBCON = (1 << USBE) | (1 << OTGPADE);      /* unfreeze, VBUS pad */
  UDCON = 0;                                  /* attach (full speed) */
  UDIEN = (1 << EORSTE);
}

uint8_t hr_usb_configured(void) { return g_configuration; }

uint8_t hr_usb_in_ready(void) {
  if (!g_configuration) return 0;
  const uint8_t saved = UENUM;
  UENUM = HR_AVR_EP_IN;
  const uint8_t ready = (UEINTX & (1 << TXINI)) != 0;
  UENUM = saved;
  return ready;
}

uint8_t hr_usb_send_in_report(const uint8_t report[HR_REPORT_SIZE]) {
  if (!g_configuration) return 0;
  const uint8_t saved = UENUM;
  UENUM = HR_AVR_EP_IN;
  uint8_t sent = 0;
  if (UEINTX & (1 << TXINI)) { /* bank free: the host read the previous report */
    for (uint8_t i = 0; i < HR_REPORT_SIZE; ++i) UEDATX = report[i];
    UEINTX &= (uint8_t) ~((1 << TXINI) | (1 << FIFOCON));
    sent = 1;
  }
  UENUM = saved;
  return sent;
}
