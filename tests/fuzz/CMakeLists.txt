# libFuzzer targets for the C++ readers of outside bytes (the protocol decoder
# has its own in tests/cpp/protocol/fuzz):
#   device_model  DeviceModel::Load      (model.json files)
#   device_uri    DeviceUri::Parse + OpenSimDevice (sim:// URIs and their queries)
#   log_header    ReadLogHeader          (the .hrlog header)
#   envelope      GainsEnvelope::Load    (gains.json, the reader the loop enforces; the
#                 Python reader's target envelope_fuzzer.py shares the corpus)
# Each target is two ctest tests:
#   fuzz_<t>_replay  its seed corpus and regressions/ through the harness, built
#                    with the project's compiler (so also under HAPTICRIG_SANITIZE);
#   fuzz_<t>         libFuzzer + ASan + UBSan (clang) for HAPTICRIG_FUZZ_TIME_S
#                    seconds from that corpus; new inputs go to the build tree,
#                    crash inputs to build/.../fuzz_artifacts/<t>/.
# A crash found becomes a regression: copy its input to <t>/regressions/.
set(HR_FUZZ_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(HR_FUZZ_SOURCES_device_model ${PROJECT_SOURCE_DIR}/cpp/src/model/device_model.cc)
set(HR_FUZZ_SOURCES_device_uri
  ${PROJECT_SOURCE_DIR}/cpp/src/transport/device_uri.cc
  ${PROJECT_SOURCE_DIR}/cpp/src/transport/sim_device.cc
  ${PROJECT_SOURCE_DIR}/cpp/src/model/device_model.cc
  ${PROJECT_SOURCE_DIR}/cpp/src/plant/plant.cc
  ${PROJECT_SOURCE_DIR}/cpp/src/device/device.cc)
set(HR_FUZZ_SOURCES_log_header
  ${PROJECT_SOURCE_DIR}/cpp/src/logging/log_writer.cc
  ${PROJECT_SOURCE_DIR}/cpp/src/logging/log_record.cc)
set(HR_FUZZ_SOURCES_envelope
  ${PROJECT_SOURCE_DIR}/cpp/src/safety/gains_envelope.cc
  ${PROJECT_SOURCE_DIR}/cpp/src/model/device_model.cc)
set(HR_FUZZ_LIBS_envelope -lcrypto)  # SHA-256 (OpenSSL, libssl-dev)
set(HR_FUZZ_TARGETS device_model device_uri log_header envelope)

foreach(t ${HR_FUZZ_TARGETS})
  set(_harness ${HR_FUZZ_DIR}/${t}/${t}_fuzzer.cc)
  add_executable(fuzz_replay_${t} ${HR_FUZZ_DIR}/replay_main.cc ${_harness})
  target_link_libraries(fuzz_replay_${t} PRIVATE hapticrig_core)
  target_compile_definitions(fuzz_replay_${t} PRIVATE HAPTICRIG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME fuzz_${t}_replay
    COMMAND fuzz_replay_${t} ${HR_FUZZ_DIR}/${t}/corpus ${HR_FUZZ_DIR}/${t}/regressions)
  set_tests_properties(fuzz_${t}_replay PROPERTIES LABELS "fuzz" TIMEOUT 60)
endforeach()

find_program(HR_FUZZ_CLANGXX NAMES clang++-14 clang++)
if(HR_FUZZ_CLANGXX)
  set(HAPTICRIG_FUZZ_TIME_S 8 CACHE STRING "Seconds each tests/fuzz target fuzzes under ctest")
  foreach(t ${HR_FUZZ_TARGETS})
    set(_bin ${CMAKE_CURRENT_BINARY_DIR}/hapticrig_${t}_fuzzer)
    set(_src ${HR_FUZZ_DIR}/${t}/${t}_fuzzer.cc ${HR_FUZZ_SOURCES_${t}})
    add_custom_command(OUTPUT ${_bin}
      COMMAND ${HR_FUZZ_CLANGXX} -std=c++17 -g -O1 -Wall -Wextra -pthread
        -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
        "-DHAPTICRIG_SOURCE_DIR=\"${PROJECT_SOURCE_DIR}\""
        -I${PROJECT_SOURCE_DIR}/cpp/include -I${EIGEN3_INCLUDE_DIR}
        ${_src} ${HR_FUZZ_LIBS_${t}} -o ${_bin}
      DEPENDS ${_src} ${HR_FUZZ_DIR}/fuzz_check.h
      COMMENT "Building the ${t} fuzzer with ${HR_FUZZ_CLANGXX}"
      VERBATIM)
    add_custom_target(${t}_fuzzer ALL DEPENDS ${_bin})
    set(_work ${CMAKE_CURRENT_BINARY_DIR}/corpus/${t})
    set(_art ${CMAKE_CURRENT_BINARY_DIR}/fuzz_artifacts/${t}/)
    file(MAKE_DIRECTORY ${_work} ${_art})
    set(_dict "")
    if(EXISTS ${HR_FUZZ_DIR}/${t}/${t}.dict)
      set(_dict -dict=${HR_FUZZ_DIR}/${t}/${t}.dict)
    endif()
    add_test(NAME fuzz_${t}
      COMMAND ${_bin} -max_total_time=${HAPTICRIG_FUZZ_TIME_S} -seed=1 -max_len=4096 ${_dict}
        -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix=${_art}
        ${_work} ${HR_FUZZ_DIR}/${t}/corpus)
    set_tests_properties(fuzz_${t} PROPERTIES LABELS "fuzz" TIMEOUT 120)
  endforeach()
else()
  message(STATUS "clang++ not found: the tests/fuzz libFuzzer targets are not built "
                 "(their corpora still replay)")
endif()
