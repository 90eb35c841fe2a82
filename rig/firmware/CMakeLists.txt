# Host build of the reference firmware's portable logic (protocol handling,
# clamp, e-stop, watchdog). The MCU build lives in rp2040/ and needs the
# Raspberry Pi Pico SDK; it is not part of this build.
add_library(hapticrig_firmware_logic STATIC
  ${CMAKE_CURRENT_SOURCE_DIR}/src/hapticrig_firmware.c)
target_include_directories(hapticrig_firmware_logic PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hapticrig_firmware_logic PUBLIC hapticrig_protocol)
