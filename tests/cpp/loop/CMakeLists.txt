# The real-time loop on the emulated hidraw rig (umockdev; the harness is
# tests/cpp/transport/emulated_hid_rig.{h,cc}). Runs under umockdev-wrapper,
# hence its own add_test rather than the *_test.cc glob.
pkg_check_modules(HR_LOOP_UMOCKDEV IMPORTED_TARGET umockdev-1.0)
find_program(HR_LOOP_UMOCKDEV_WRAPPER umockdev-wrapper)
if(HR_LOOP_UMOCKDEV_FOUND AND HR_LOOP_UMOCKDEV_WRAPPER AND TARGET hapticrig_firmware_logic)
  add_executable(loop_hid_emulated
    ${CMAKE_CURRENT_SOURCE_DIR}/hid_emulated_loop.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/../transport/emulated_hid_rig.cc)
  target_link_libraries(loop_hid_emulated PRIVATE
    hapticrig_core hapticrig_firmware_logic PkgConfig::HR_LOOP_UMOCKDEV PkgConfig::HIDAPI
    GTest::gtest GTest::gtest_main)
  target_compile_definitions(loop_hid_emulated PRIVATE
    HAPTICRIG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME loop_hid_emulated
    COMMAND ${HR_LOOP_UMOCKDEV_WRAPPER} $<TARGET_FILE:loop_hid_emulated>)
  set_tests_properties(loop_hid_emulated PROPERTIES LABELS "loop" TIMEOUT 120)

  # Faults injected on the device side of the emulated rig (issue 8).
  add_executable(loop_hid_emulated_faults
    ${CMAKE_CURRENT_SOURCE_DIR}/hid_emulated_faults.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/../transport/emulated_hid_rig.cc)
  target_link_libraries(loop_hid_emulated_faults PRIVATE
    hapticrig_core hapticrig_firmware_logic PkgConfig::HR_LOOP_UMOCKDEV PkgConfig::HIDAPI
    GTest::gtest GTest::gtest_main)
  target_compile_definitions(loop_hid_emulated_faults PRIVATE
    HAPTICRIG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME loop_hid_emulated_faults
    COMMAND ${HR_LOOP_UMOCKDEV_WRAPPER} $<TARGET_FILE:loop_hid_emulated_faults>)
  set_tests_properties(loop_hid_emulated_faults PROPERTIES LABELS "faults;loop" TIMEOUT 120)
  if(HAPTICRIG_SANITIZE)
    # The ASan runtime is not first in LD_PRELOAD under umockdev-wrapper; that is fine here.
    set_tests_properties(loop_hid_emulated_faults PROPERTIES
      ENVIRONMENT "ASAN_OPTIONS=verify_asan_link_order=0")
  endif()

  # Any law from Python on hid:// (wall, LTI, rig/scenes/hid-wall.toml): the
  # interpreter under umockdev-wrapper with the emulated rig's ctypes library
  # (built by tests/cpp/experiments/CMakeLists.txt).
  if(TARGET hr_emulated_rig_c AND TARGET _core)
    add_test(NAME loop_hid_laws
      COMMAND ${HR_LOOP_UMOCKDEV_WRAPPER} ${Python_EXECUTABLE} -m pytest -q -s -p no:cacheprovider
              ${CMAKE_CURRENT_SOURCE_DIR}/hid_laws.py
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    set(_hr_laws_env
      "PYTHONPATH=${PROJECT_SOURCE_DIR}/python:${CMAKE_BINARY_DIR}/python"
      "HAPTICRIG_EMULATED_RIG_LIB=$<TARGET_FILE:hr_emulated_rig_c>")
    if(HAPTICRIG_SANITIZE)
      # As for experiments_hid_emulated: preload the ASan runtime (and libstdc++).
      foreach(_lib libasan.so libstdc++.so)
        execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=${_lib}
                        OUTPUT_VARIABLE _path OUTPUT_STRIP_TRAILING_WHITESPACE)
        list(APPEND _hr_laws_preload ${_path})
      endforeach()
      string(REPLACE ";" ":" _hr_laws_preload "${_hr_laws_preload}")
      list(APPEND _hr_laws_env "LD_PRELOAD=${_hr_laws_preload}"
        "ASAN_OPTIONS=verify_asan_link_order=0:detect_leaks=0:halt_on_error=1")
    else()
      list(APPEND _hr_laws_env "ASAN_OPTIONS=verify_asan_link_order=0")
    endif()
    set_tests_properties(loop_hid_laws PROPERTIES LABELS "loop" TIMEOUT 300
      ENVIRONMENT "${_hr_laws_env}")
  endif()
else()
  message(STATUS "umockdev not found: the loop's emulated hidraw test is not built")
endif()
