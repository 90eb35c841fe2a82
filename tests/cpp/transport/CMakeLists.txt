# The emulated hidraw rig (umockdev): the real hidapi, the kernel file
# interface and the rig protocol end to end. Runs under umockdev-wrapper,
# which preloads libumockdev-preload; hence its own add_test, not the glob.
pkg_check_modules(UMOCKDEV IMPORTED_TARGET umockdev-1.0)
find_program(UMOCKDEV_WRAPPER umockdev-wrapper)
if(UMOCKDEV_FOUND AND UMOCKDEV_WRAPPER AND TARGET hapticrig_firmware_logic)
  add_executable(transport_hid_emulated
    ${CMAKE_CURRENT_SOURCE_DIR}/hid_emulated_session.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/emulated_hid_rig.cc)
  target_link_libraries(transport_hid_emulated PRIVATE
    hapticrig_core hapticrig_firmware_logic PkgConfig::UMOCKDEV PkgConfig::HIDAPI
    GTest::gtest GTest::gtest_main)
  target_compile_definitions(transport_hid_emulated PRIVATE
    HAPTICRIG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME transport_hid_emulated
    COMMAND ${UMOCKDEV_WRAPPER} $<TARGET_FILE:transport_hid_emulated>)
  # With HAPTICRIG_SANITIZE the ASan runtime is not first in LD_PRELOAD; that is fine here.
  set_tests_properties(transport_hid_emulated PROPERTIES LABELS "transport" TIMEOUT 120
    ENVIRONMENT "ASAN_OPTIONS=verify_asan_link_order=0")

  # The same for libusb, through umockdev's ioctl interface playing usbfs.
  add_executable(transport_usb_emulated
    ${CMAKE_CURRENT_SOURCE_DIR}/usb_emulated_session.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/emulated_usb_rig.cc)
  target_link_libraries(transport_usb_emulated PRIVATE
    hapticrig_core hapticrig_firmware_logic PkgConfig::UMOCKDEV PkgConfig::LIBUSB
    GTest::gtest GTest::gtest_main)
  add_test(NAME transport_usb_emulated
    COMMAND ${UMOCKDEV_WRAPPER} $<TARGET_FILE:transport_usb_emulated>)
  set_tests_properties(transport_usb_emulated PROPERTIES LABELS "transport" TIMEOUT 120
    ENVIRONMENT "ASAN_OPTIONS=verify_asan_link_order=0")
else()
  message(STATUS "umockdev not found: the emulated hidraw rig test is not built "
                 "(apt-get install umockdev libumockdev-dev)")
endif()

# The libusb test uses libusb's status constants directly.
if(TARGET transport_usb_device_test)
  target_link_libraries(transport_usb_device_test PRIVATE PkgConfig::LIBUSB)
endif()
