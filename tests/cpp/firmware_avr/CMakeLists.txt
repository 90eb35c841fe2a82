# The compiled ATmega32u4 firmware (rig/firmware/avr32u4) on simavr.
# 1. The firmware is cross-compiled with Debian's gcc-avr as an external
#    project (its own configure with the AVR toolchain file); the build prints
#    avr-size.
# 2. A harness (avr_rig.*) links libsimavr, loads that ELF on a simulated
#    ATmega32u4 at 16 MHz, plays the USB host through simavr's USB controller
#    and the plant at the pins.
# 3. The tests run it directly and behind the umockdev-emulated hidraw node.
#    The programs end in _emulated so that .ci/sanitize builds and runs them too.
find_program(HR_AVR_GCC avr-gcc)
# Not pkg_check_modules: simavr.pc lists libelf (for the static library), whose
# .pc file only libelf-dev has; the shared libsimavr links libelf itself.
find_path(HR_SIMAVR_INCLUDE_DIR sim_avr.h PATH_SUFFIXES simavr)
find_library(HR_SIMAVR_LIBRARY NAMES libsimavr.so simavr)
if(NOT HR_AVR_GCC OR NOT HR_SIMAVR_INCLUDE_DIR OR NOT HR_SIMAVR_LIBRARY)
  message(STATUS "gcc-avr or libsimavr-dev not found: the ATmega32u4 firmware and its simavr "
                 "tests are not built (apt-get install gcc-avr avr-libc simavr libsimavr-dev)")
  return()
endif()

include(ExternalProject)
set(HR_AVR_BUILD_DIR ${CMAKE_CURRENT_BINARY_DIR}/avr32u4)
set(HR_AVR_ELF ${HR_AVR_BUILD_DIR}/hapticrig_avr32u4.elf)
ExternalProject_Add(hapticrig_avr32u4_firmware
  SOURCE_DIR ${PROJECT_SOURCE_DIR}/rig/firmware/avr32u4
  BINARY_DIR ${HR_AVR_BUILD_DIR}
  CMAKE_ARGS -DCMAKE_TOOLCHAIN_FILE=${PROJECT_SOURCE_DIR}/rig/firmware/avr32u4/toolchain-avr.cmake
             -DCMAKE_BUILD_TYPE=MinSizeRel
  BUILD_ALWAYS ON
  INSTALL_COMMAND ""
  BUILD_BYPRODUCTS ${HR_AVR_ELF})

# The same firmware built as a board flashed with serial EMU0001: the serial
# the existing emulated-rig tests address.
set(HR_AVR_EMU_ELF ${CMAKE_CURRENT_BINARY_DIR}/avr32u4_emu/hapticrig_avr32u4.elf)
ExternalProject_Add(hapticrig_avr32u4_firmware_emu
  SOURCE_DIR ${PROJECT_SOURCE_DIR}/rig/firmware/avr32u4
  BINARY_DIR ${CMAKE_CURRENT_BINARY_DIR}/avr32u4_emu
  CMAKE_ARGS -DCMAKE_TOOLCHAIN_FILE=${PROJECT_SOURCE_DIR}/rig/firmware/avr32u4/toolchain-avr.cmake
             -DCMAKE_BUILD_TYPE=MinSizeRel -DHAPTICRIG_AVR_SERIAL=EMU0001
  BUILD_ALWAYS ON
  INSTALL_COMMAND ""
  BUILD_BYPRODUCTS ${HR_AVR_EMU_ELF})

# The vendor-class variant (1209:4853, usb://) of the same sources, with serial
# USB0001: the serial the existing usb:// emulated-rig tests address.
set(HR_AVR_VENDOR_ELF ${CMAKE_CURRENT_BINARY_DIR}/avr32u4_vendor/hapticrig_avr32u4.elf)
ExternalProject_Add(hapticrig_avr32u4_firmware_vendor
  SOURCE_DIR ${PROJECT_SOURCE_DIR}/rig/firmware/avr32u4
  BINARY_DIR ${CMAKE_CURRENT_BINARY_DIR}/avr32u4_vendor
  CMAKE_ARGS -DCMAKE_TOOLCHAIN_FILE=${PROJECT_SOURCE_DIR}/rig/firmware/avr32u4/toolchain-avr.cmake
             -DCMAKE_BUILD_TYPE=MinSizeRel -DHAPTICRIG_AVR_SERIAL=USB0001
             -DHAPTICRIG_AVR_USB_CLASS=vendor
  BUILD_ALWAYS ON
  INSTALL_COMMAND ""
  BUILD_BYPRODUCTS ${HR_AVR_VENDOR_ELF})

add_library(hapticrig_avr_rig STATIC ${CMAKE_CURRENT_SOURCE_DIR}/avr_rig.cc)
target_include_directories(hapticrig_avr_rig PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(hapticrig_avr_rig PUBLIC hapticrig_core ${HR_SIMAVR_LIBRARY})
target_include_directories(hapticrig_avr_rig SYSTEM PUBLIC ${HR_SIMAVR_INCLUDE_DIR})
add_dependencies(hapticrig_avr_rig hapticrig_avr32u4_firmware)

add_executable(firmware_avr_mcu_emulated ${CMAKE_CURRENT_SOURCE_DIR}/avr_firmware_session.cc)
target_link_libraries(firmware_avr_mcu_emulated PRIVATE hapticrig_avr_rig GTest::gtest GTest::gtest_main)
target_compile_definitions(firmware_avr_mcu_emulated PRIVATE HAPTICRIG_AVR_ELF="${HR_AVR_ELF}"
  HAPTICRIG_AVR_VENDOR_ELF="${HR_AVR_VENDOR_ELF}")
add_dependencies(firmware_avr_mcu_emulated hapticrig_avr32u4_firmware_vendor)
add_test(NAME firmware_avr_mcu_emulated COMMAND firmware_avr_mcu_emulated)
set(HR_AVR_LSAN "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan_simavr.supp")
set_tests_properties(firmware_avr_mcu_emulated PROPERTIES LABELS "firmware_avr" TIMEOUT 120
  ENVIRONMENT "${HR_AVR_LSAN}")

# Behind the umockdev-emulated hidraw node: hidapi and the host loop against
# the compiled firmware.
pkg_check_modules(HR_AVR_UMOCKDEV IMPORTED_TARGET umockdev-1.0)
find_program(HR_AVR_UMOCKDEV_WRAPPER umockdev-wrapper)
if(HR_AVR_UMOCKDEV_FOUND AND HR_AVR_UMOCKDEV_WRAPPER AND TARGET hapticrig_firmware_logic)
  set(HR_EMU_RIG ${PROJECT_SOURCE_DIR}/tests/cpp/transport/emulated_hid_rig.cc)
  add_executable(firmware_avr_hid_emulated
    ${CMAKE_CURRENT_SOURCE_DIR}/avr_hid_emulated_session.cc ${HR_EMU_RIG})
  target_include_directories(firmware_avr_hid_emulated PRIVATE ${PROJECT_SOURCE_DIR}/tests/cpp/transport)
  target_link_libraries(firmware_avr_hid_emulated PRIVATE hapticrig_avr_rig hapticrig_firmware_logic
    PkgConfig::HR_AVR_UMOCKDEV PkgConfig::HIDAPI GTest::gtest GTest::gtest_main)
  target_compile_definitions(firmware_avr_hid_emulated PRIVATE HAPTICRIG_AVR_ELF="${HR_AVR_ELF}"
    HAPTICRIG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME firmware_avr_hid_emulated
    COMMAND ${HR_AVR_UMOCKDEV_WRAPPER} $<TARGET_FILE:firmware_avr_hid_emulated>)
  set_tests_properties(firmware_avr_hid_emulated PROPERTIES LABELS "firmware_avr" TIMEOUT 180
    ENVIRONMENT "ASAN_OPTIONS=verify_asan_link_order=0;${HR_AVR_LSAN}")

  # The existing emulated-rig tests, unchanged, against the compiled firmware.
  add_executable(firmware_avr_existing_emulated
    ${CMAKE_CURRENT_SOURCE_DIR}/existing_tests_main.cc
    ${PROJECT_SOURCE_DIR}/tests/cpp/transport/hid_emulated_session.cc
    ${PROJECT_SOURCE_DIR}/tests/cpp/loop/hid_emulated_faults.cc
    ${PROJECT_SOURCE_DIR}/tests/cpp/loop/hid_emulated_loop.cc
    ${HR_EMU_RIG})
  target_include_directories(firmware_avr_existing_emulated PRIVATE
    ${PROJECT_SOURCE_DIR}/tests/cpp/transport ${PROJECT_SOURCE_DIR}/tests/cpp/loop)
  target_link_libraries(firmware_avr_existing_emulated PRIVATE hapticrig_avr_rig
    hapticrig_firmware_logic PkgConfig::HR_AVR_UMOCKDEV PkgConfig::HIDAPI GTest::gtest)
  target_compile_definitions(firmware_avr_existing_emulated PRIVATE
    HAPTICRIG_AVR_EMU_ELF="${HR_AVR_EMU_ELF}" HAPTICRIG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(firmware_avr_existing_emulated hapticrig_avr32u4_firmware_emu)
  # Three are left out: two check what only the x86 device side can give, the
  # sysfs product string (the board says "haptic rig (ATmega32u4)") and
  # sample-for-sample equality with the sim transport (the firmware adds PWM
  # quantization and its own command latency; avr_hid_emulated_session.cc
  # compares within tolerance instead); the third compares the device clock
  # with the wall clock to 0.1 s, and the simulated MCU's device-clocked loop
  # runs at the simulator's pace, which on a loaded 2-core machine falls
  # behind the wall clock by more than that (1 run in 3 here).
  add_test(NAME firmware_avr_existing_emulated
    COMMAND ${HR_AVR_UMOCKDEV_WRAPPER} $<TARGET_FILE:firmware_avr_existing_emulated>
      --gtest_filter=-HidEmulated.ListAttachedRigsDescribesTheEmulatedRig:HidEmulated.TwoSecondSessionMatchesTheSimTransportSampleForSample:LoopOnEmulatedHid.UnplugEndsWithZeroForceAndACompleteLog)
  set_tests_properties(firmware_avr_existing_emulated PROPERTIES LABELS "firmware_avr"
    TIMEOUT 240 ENVIRONMENT "ASAN_OPTIONS=verify_asan_link_order=0;${HR_AVR_LSAN}")
endif()

# usb:// (libusb, the umockdev-emulated usbfs URB interface) against the
# compiled vendor-class firmware: the existing usb:// emulated-rig tests.
if(HR_AVR_UMOCKDEV_FOUND AND HR_AVR_UMOCKDEV_WRAPPER AND TARGET hapticrig_firmware_logic)
  add_executable(firmware_avr_usb_emulated
    ${CMAKE_CURRENT_SOURCE_DIR}/usb_tests_main.cc
    ${PROJECT_SOURCE_DIR}/tests/cpp/transport/usb_emulated_session.cc
    ${PROJECT_SOURCE_DIR}/tests/cpp/transport/emulated_usb_rig.cc
    ${HR_EMU_RIG})
  target_include_directories(firmware_avr_usb_emulated PRIVATE ${PROJECT_SOURCE_DIR}/tests/cpp/transport)
  target_link_libraries(firmware_avr_usb_emulated PRIVATE hapticrig_avr_rig hapticrig_firmware_logic
    PkgConfig::HR_AVR_UMOCKDEV PkgConfig::LIBUSB GTest::gtest)
  target_compile_definitions(firmware_avr_usb_emulated PRIVATE
    HAPTICRIG_AVR_VENDOR_ELF="${HR_AVR_VENDOR_ELF}")
  add_dependencies(firmware_avr_usb_emulated hapticrig_avr32u4_firmware_vendor)
  # Left out: sample-for-sample equality with the sim transport (the firmware
  # adds PWM quantization and its command latency; the hid:// 2 s session in
  # avr_hid_emulated_session.cc compares within tolerance instead).
  add_test(NAME firmware_avr_usb_emulated
    COMMAND ${HR_AVR_UMOCKDEV_WRAPPER} $<TARGET_FILE:firmware_avr_usb_emulated>
      --gtest_filter=-UsbEmulated.OneSecondSessionMatchesTheSimTransportSampleForSample)
  set_tests_properties(firmware_avr_usb_emulated PROPERTIES LABELS "firmware_avr" TIMEOUT 240
    ENVIRONMENT "ASAN_OPTIONS=verify_asan_link_order=0;${HR_AVR_LSAN}")
endif()

# hid:// end to end from Python (hapticrig identify, validate --experiment
# stability) through the compiled firmware: the hr_emu_rig_* ctypes library of
# tests/cpp/experiments with the firmware on simavr behind the node.
if(HR_AVR_UMOCKDEV_FOUND AND HR_AVR_UMOCKDEV_WRAPPER AND TARGET hapticrig_firmware_logic)
  add_library(hr_emulated_avr_rig_c SHARED ${CMAKE_CURRENT_SOURCE_DIR}/avr_rig_c.cc ${HR_EMU_RIG})
  target_include_directories(hr_emulated_avr_rig_c PRIVATE ${PROJECT_SOURCE_DIR}/tests/cpp/transport)
  target_link_libraries(hr_emulated_avr_rig_c PRIVATE hapticrig_avr_rig hapticrig_firmware_logic
    PkgConfig::HR_AVR_UMOCKDEV)
  target_compile_definitions(hr_emulated_avr_rig_c PRIVATE HAPTICRIG_AVR_EMU_ELF="${HR_AVR_EMU_ELF}")
  add_dependencies(hr_emulated_avr_rig_c hapticrig_avr32u4_firmware_emu)
  set_target_properties(hr_emulated_avr_rig_c PROPERTIES CXX_VISIBILITY_PRESET hidden)
  target_link_options(hr_emulated_avr_rig_c PRIVATE "LINKER:--exclude-libs,ALL")
  # Not in the sanitizer build (.ci/sanitize builds the *_emulated programs, not
  # this library): the Python path is covered there by experiments_hid_emulated.
  if(TARGET _core AND NOT HAPTICRIG_SANITIZE)
    add_test(NAME firmware_avr_hid_experiments
      COMMAND ${HR_AVR_UMOCKDEV_WRAPPER} ${Python_EXECUTABLE} -m pytest -q -s -p no:cacheprovider
              ${CMAKE_CURRENT_SOURCE_DIR}/avr_hid_experiments.py
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    set_tests_properties(firmware_avr_hid_experiments PROPERTIES LABELS "firmware_avr" TIMEOUT 300
      ENVIRONMENT "PYTHONPATH=${PROJECT_SOURCE_DIR}/python:${CMAKE_BINARY_DIR}/python;HAPTICRIG_EMULATED_RIG_LIB=$<TARGET_FILE:hr_emulated_avr_rig_c>;ASAN_OPTIONS=verify_asan_link_order=0")
  endif()
endif()
