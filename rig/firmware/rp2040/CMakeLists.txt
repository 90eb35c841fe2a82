# MCU build of the reference firmware for the Raspberry Pi RP2040 (Pico SDK +
# TinyUSB). Not part of the host build; see ../README.md.
#   export PICO_SDK_PATH=/path/to/pico-sdk
#   cmake -S rig/firmware/rp2040 -B build/rp2040 && cmake --build build/rp2040
cmake_minimum_required(VERSION 3.13)
include($ENV{PICO_SDK_PATH}/external/pico_sdk_import.cmake)
project(hapticrig_rp2040 C CXX ASM)
set(CMAKE_C_STANDARD 11)
pico_sdk_init()

add_executable(hapticrig_rp2040
  main.c
  hal_rp2040.c
  usb_descriptors.c
  ${CMAKE_CURRENT_LIST_DIR}/../src/hapticrig_firmware.c
  ${CMAKE_CURRENT_LIST_DIR}/../../protocol/hapticrig_protocol.c)
target_include_directories(hapticrig_rp2040 PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}
  ${CMAKE_CURRENT_LIST_DIR}/../include
  ${CMAKE_CURRENT_LIST_DIR}/../../protocol/include)
target_link_libraries(hapticrig_rp2040 PRIVATE
  pico_stdlib pico_unique_id hardware_pwm hardware_gpio tinyusb_device tinyusb_board)
pico_add_extra_outputs(hapticrig_rp2040)
