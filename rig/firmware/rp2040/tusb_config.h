/* TinyUSB configuration: one HID interface, full speed, 64-byte reports. */
#ifndef HAPTICRIG_TUSB_CONFIG_H_
#define HAPTICRIG_TUSB_CONFIG_H_

#define CFG_TUSB_RHPORT0_MODE (OPT_MODE_DEVICE | OPT_MODE_FULL_SPEED)
#define CFG_TUSB_OS OPT_OS_PICO
#define CFG_TUD_ENDPOINT0_SIZE 64
#define CFG_TUD_HID 1
#define CFG_TUD_CDC 0
#define CFG_TUD_MSC 0
#define CFG_TUD_MIDI 0
#define CFG_TUD_VENDOR 0
#define CFG_TUD_HID_EP_BUFSIZE 64

#endif /* HAPTICRIG_TUSB_CONFIG_H_ */
