# hapticrig ATmega32u4 rig firmware (Debian: gcc-avr avr-libc binutils-avr).
#   cmake -S rig/firmware/avr32u4 -B build/avr -G Ninja \
#         -DCMAKE_TOOLCHAIN_FILE=rig/firmware/avr32u4/toolchain-avr.cmake
#   cmake --build build/avr          # hapticrig_avr32u4.elf / .hex, prints avr-size
#   avrdude -p atmega32u4 -c avr109 -P /dev/ttyACM0 -U flash:w:build/avr/hapticrig_avr32u4.hex:i
cmake_minimum_required(VERSION 3.18)
project(hapticrig_avr32u4 LANGUAGES C)

set(HAPTICRIG_AVR_MCU atmega32u4 CACHE STRING "avr-gcc -mmcu")
set(HAPTICRIG_AVR_F_CPU 16000000 CACHE STRING "CPU clock [Hz] (the USB PLL needs 16 MHz)")
set(HAPTICRIG_AVR_SERIAL "AVR32U4-0001" CACHE STRING "USB serial number / DESCRIPTION serial (<= 16 ASCII)")
set(HAPTICRIG_AVR_PICOMETRES_PER_COUNT "25000000UL" CACHE STRING
    "encoder resolution, picometres per (x4) count (25000000: 40000 counts/m)")
set(HAPTICRIG_AVR_NANONEWTONS_PER_UNIT "1000000UL" CACHE STRING
    "force of one command unit in nanonewtons (1000000: 1 mN)")
set(HAPTICRIG_AVR_MAX_FORCE_UNITS "8000u" CACHE STRING "force at full PWM duty [command units]")
set(HAPTICRIG_AVR_USB_CLASS "hid" CACHE STRING
    "hid: the HID rig 1209:4852 (hid://); vendor: the vendor-class rig 1209:4853 (usb://)")
set_property(CACHE HAPTICRIG_AVR_USB_CLASS PROPERTY STRINGS hid vendor)
if(HAPTICRIG_AVR_USB_CLASS STREQUAL "vendor")
  set(HR_AVR_VENDOR 1)
elseif(HAPTICRIG_AVR_USB_CLASS STREQUAL "hid")
  set(HR_AVR_VENDOR 0)
else()
  message(FATAL_ERROR "HAPTICRIG_AVR_USB_CLASS must be hid or vendor, got "
                      "'${HAPTICRIG_AVR_USB_CLASS}'")
endif()

get_filename_component(HR_RIG_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../.. ABSOLUTE)
add_executable(hapticrig_avr32u4
  main.c hal_avr32u4.c usb_hid.c
  ${HR_RIG_DIR}/firmware/src/hapticrig_firmware.c
  ${HR_RIG_DIR}/protocol/hapticrig_protocol.c)
set_target_properties(hapticrig_avr32u4 PROPERTIES SUFFIX ".elf")
target_include_directories(hapticrig_avr32u4 PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR} ${HR_RIG_DIR}/firmware/include ${HR_RIG_DIR}/protocol/include)
target_compile_definitions(hapticrig_avr32u4 PRIVATE
  F_CPU=${HAPTICRIG_AVR_F_CPU}UL
  HR_AVR_SERIAL="${HAPTICRIG_AVR_SERIAL}"
  HR_AVR_PICOMETRES_PER_COUNT=${HAPTICRIG_AVR_PICOMETRES_PER_COUNT}
  HR_AVR_NANONEWTONS_PER_UNIT=${HAPTICRIG_AVR_NANONEWTONS_PER_UNIT}
  HR_AVR_MAX_FORCE_UNITS=${HAPTICRIG_AVR_MAX_FORCE_UNITS}
  HR_AVR_USB_VENDOR=${HR_AVR_VENDOR})
target_compile_options(hapticrig_avr32u4 PRIVATE
  -mmcu=${HAPTICRIG_AVR_MCU} -Os -std=gnu11 -Wall -Wextra -Werror
  -ffunction-sections -fdata-sections)
# hr_avr_fw_layout is read only by debuggers and the simulator harness: keep it.
target_link_options(hapticrig_avr32u4 PRIVATE -mmcu=${HAPTICRIG_AVR_MCU} -Wl,--gc-sections
  -Wl,--undefined=hr_avr_fw_layout)
add_custom_command(TARGET hapticrig_avr32u4 POST_BUILD
  COMMAND ${AVR_OBJCOPY} -O ihex -j .text -j .data hapticrig_avr32u4.elf hapticrig_avr32u4.hex
  COMMAND ${AVR_SIZE} --format=avr --mcu=${HAPTICRIG_AVR_MCU} hapticrig_avr32u4.elf
  WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  COMMENT "hapticrig_avr32u4: hex and avr-size (ATmega32u4: 28,672 B flash below the 4 KiB "
          "bootloader, 2,560 B SRAM)")
