# libFuzzer target for the protocol decoders, built with Debian's clang
# (the main build may use gcc) and run for a bounded time as a ctest test.
find_program(HR_FUZZ_CLANG NAMES clang-14 clang)
if(HR_FUZZ_CLANG AND TARGET hapticrig_firmware_logic)
  set(HR_FUZZ_TIME_S 20 CACHE STRING "Seconds the protocol fuzzer runs under ctest")
  set(_fuzzer ${CMAKE_CURRENT_BINARY_DIR}/hapticrig_protocol_fuzzer)
  set(_src
    ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/protocol_fuzzer.c
    ${PROJECT_SOURCE_DIR}/rig/protocol/hapticrig_protocol.c
    ${PROJECT_SOURCE_DIR}/rig/firmware/src/hapticrig_firmware.c)
  add_custom_command(OUTPUT ${_fuzzer}
    COMMAND ${HR_FUZZ_CLANG} -std=c11 -g -O1 -Wall -Wextra
      -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
      -I${PROJECT_SOURCE_DIR}/rig/protocol/include -I${PROJECT_SOURCE_DIR}/rig/firmware/include
      ${_src} -o ${_fuzzer}
    DEPENDS ${_src}
      ${PROJECT_SOURCE_DIR}/rig/protocol/include/hapticrig_protocol.h
      ${PROJECT_SOURCE_DIR}/rig/firmware/include/hapticrig_firmware.h
    COMMENT "Building the protocol fuzzer with ${HR_FUZZ_CLANG}")
  add_custom_target(protocol_fuzzer ALL DEPENDS ${_fuzzer})
  file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/fuzz_artifacts)
  add_test(NAME protocol_fuzz
    COMMAND ${_fuzzer} -max_total_time=${HR_FUZZ_TIME_S} -seed=1 -max_len=130
      -print_final_stats=1 -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/fuzz_artifacts/)
  set_tests_properties(protocol_fuzz PROPERTIES LABELS "protocol" TIMEOUT 120)
else()
  message(STATUS "clang not found: the protocol fuzzer is not built (apt-get install clang)")
endif()
