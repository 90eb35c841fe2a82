/* USB descriptors of the HID-class rig: VID:PID 1209:4852, one HID interface
 * with interrupt IN and OUT endpoints polled every 1 ms (full speed). The
 * report descriptor is the protocol's (hr_hid_report_descriptor). */
#include <string.h>

#include "hapticrig_protocol.h"
#include "pico/unique_id.h"
#include "tusb.h"

enum { ITF_NUM_HID = 0, ITF_NUM_TOTAL };
#define EPNUM_HID 0x01
#define CONFIG_TOTAL_LEN (TUD_CONFIG_DESC_LEN + TUD_HID_INOUT_DESC_LEN)

static const tusb_desc_device_t kDeviceDescriptor = {
    .bLength = sizeof(tusb_desc_device_t),
    .bDescriptorType = TUSB_DESC_DEVICE,
    .bcdUSB = 0x0200,
    .bDeviceClass = 0x00,
    .bDeviceSubClass = 0x00,
    .bDeviceProtocol = 0x00,
    .bMaxPacketSize0 = CFG_TUD_ENDPOINT0_SIZE,
    .idVendor = HR_USB_VID,
    .idProduct = HR_USB_PID_HID,
    .bcdDevice = 0x0100,
    .iManufacturer = 1,
    .iProduct = 2,
    .iSerialNumber = 3,
    .bNumConfigurations = 1};

uint8_t const* tud_descriptor_device_cb(void) { return (uint8_t const*)&kDeviceDescriptor; }

uint8_t const* tud_hid_descriptor_report_cb(uint8_t instance) {
  (void)instance;
  return hr_hid_report_descriptor;
}

static const uint8_t kConfiguration[] = {
    TUD_CONFIG_DESCRIPTOR(1, ITF_NUM_TOTAL, 0, CONFIG_TOTAL_LEN, 0x00, 100),
    TUD_HID_INOUT_DESCRIPTOR(ITF_NUM_HID, 0, HID_ITF_PROTOCOL_NONE, HR_HID_REPORT_DESCRIPTOR_SIZE,
                             EPNUM_HID, 0x80 | EPNUM_HID, CFG_TUD_HID_EP_BUFSIZE, 1)};

uint8_t const* tud_descriptor_configuration_cb(uint8_t index) {
  (void)index;
  return kConfiguration;
}

static uint16_t string_buffer[32];

uint16_t const* tud_descriptor_string_cb(uint8_t index, uint16_t langid) {
  (void)langid;
  char ascii[2 * PICO_UNIQUE_BOARD_ID_SIZE_BYTES + 1];
  const char* s;
  switch (index) {
    case 0:
      string_buffer[1] = 0x0409; /* English (US) */
      string_buffer[0] = (uint16_t)((TUSB_DESC_STRING << 8) | 4);
      return string_buffer;
    case 1: s = "hapticrig"; break;
    case 2: s = "hapticrig haptic rig"; break;
    case 3:
      pico_get_unique_board_id_string(ascii, sizeof ascii);
      s = ascii;
      break;
    default: return NULL;
  }
  size_t n = strlen(s);
  if (n > 31) n = 31;
  for (size_t i = 0; i < n; ++i) string_buffer[1 + i] = (uint16_t)s[i];
  string_buffer[0] = (uint16_t)((TUSB_DESC_STRING << 8) | (2 * n + 2));
  return string_buffer;
}
