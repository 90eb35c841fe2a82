# The Section VI experiments on a hid:// device: the Python experiment code
# (python/hapticrig/experiments) drives the C++ real-time loop of hapticrig._core
# through the real hidapi against the emulated hidraw rig of
# tests/cpp/transport/emulated_hid_rig.{h,cc}. The rig is put on the umockdev
# testbed by a small shared library (emulated_rig_c.cc) that the Python test
# loads with ctypes, in the same process as hidapi; the whole interpreter runs
# under umockdev-wrapper.
pkg_check_modules(HR_EXP_UMOCKDEV IMPORTED_TARGET umockdev-1.0)
find_program(HR_EXP_UMOCKDEV_WRAPPER umockdev-wrapper)
if(HR_EXP_UMOCKDEV_FOUND AND HR_EXP_UMOCKDEV_WRAPPER AND TARGET hapticrig_firmware_logic
   AND TARGET _core)
  add_library(hr_emulated_rig_c SHARED
    ${CMAKE_CURRENT_SOURCE_DIR}/emulated_rig_c.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/../transport/emulated_hid_rig.cc)
  target_link_libraries(hr_emulated_rig_c PRIVATE
    hapticrig_core hapticrig_firmware_logic PkgConfig::HR_EXP_UMOCKDEV)
  # Keep the static hapticrig_core copy private to this library (the _core module has its own).
  set_target_properties(hr_emulated_rig_c PROPERTIES CXX_VISIBILITY_PRESET hidden)
  target_link_options(hr_emulated_rig_c PRIVATE "LINKER:--exclude-libs,ALL")
  add_test(NAME experiments_hid_emulated
    COMMAND ${HR_EXP_UMOCKDEV_WRAPPER} ${Python_EXECUTABLE} -m pytest -q -s -p no:cacheprovider
            ${CMAKE_CURRENT_SOURCE_DIR}/hid_experiments.py
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set(_hr_exp_env
    "PYTHONPATH=${PROJECT_SOURCE_DIR}/python:${CMAKE_BINARY_DIR}/python"
    "HAPTICRIG_EMULATED_RIG_LIB=$<TARGET_FILE:hr_emulated_rig_c>")
  if(HAPTICRIG_SANITIZE)
    # The interpreter is not built with ASan: preload its runtime (and libstdc++,
    # so ASan can intercept C++ throws) as .ci/sanitize does for the Python suite;
    # umockdev-wrapper puts its own library first. No leak check: CPython keeps
    # objects alive at exit by design.
    foreach(_lib libasan.so libstdc++.so)
      execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=${_lib}
                      OUTPUT_VARIABLE _path OUTPUT_STRIP_TRAILING_WHITESPACE)
      list(APPEND _hr_exp_preload ${_path})
    endforeach()
    string(REPLACE ";" ":" _hr_exp_preload "${_hr_exp_preload}")  # umockdev-wrapper splits on spaces
    list(APPEND _hr_exp_env "LD_PRELOAD=${_hr_exp_preload}"
      "ASAN_OPTIONS=verify_asan_link_order=0:detect_leaks=0:halt_on_error=1")
  else()
    list(APPEND _hr_exp_env "ASAN_OPTIONS=verify_asan_link_order=0")
  endif()
  set_tests_properties(experiments_hid_emulated PROPERTIES LABELS "experiments" TIMEOUT 300
    ENVIRONMENT "${_hr_exp_env}")
else()
  message(STATUS "umockdev or the Python module not built: the hid:// experiment test is off")
endif()
