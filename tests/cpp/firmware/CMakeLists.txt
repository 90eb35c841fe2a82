# The firmware logic test needs the firmware library (not part of hapticrig_core).
if(TARGET firmware_firmware_logic_test AND TARGET hapticrig_firmware_logic)
  target_link_libraries(firmware_firmware_logic_test PRIVATE hapticrig_firmware_logic)
endif()
