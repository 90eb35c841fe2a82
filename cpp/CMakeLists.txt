# The C++ core: one static library, globbed by layer so that each layer adds
# files without touching the build. See ../shared/DESIGN.md for the layers.
file(GLOB_RECURSE HR_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
add_library(hapticrig_core STATIC ${HR_CORE_SOURCES})
target_include_directories(hapticrig_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(hapticrig_core
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads hapticrig_protocol
  PRIVATE Ceres::ceres PkgConfig::HIDAPI PkgConfig::LIBUSB OpenSSL::Crypto)

if(HAPTICRIG_BUILD_PYTHON)
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB HR_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bindings/*.cc)
  pybind11_add_module(_core ${HR_BINDING_SOURCES})
  target_link_libraries(_core PRIVATE hapticrig_core)
  target_include_directories(_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/bindings)
  install(TARGETS _core LIBRARY DESTINATION hapticrig)
  if(NOT DEFINED SKBUILD)
    # Developer builds: PYTHONPATH=python:BUILD/python finds this _core through
    # pkgutil.extend_path in hapticrig/__init__.py.
    set_target_properties(_core PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python/hapticrig)
  endif()
endif()

if(HAPTICRIG_BUILD_BENCHMARKS)
  find_package(benchmark QUIET)
  file(GLOB HR_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/*_bench.cc)
  if(benchmark_FOUND)
    foreach(src ${HR_BENCH_SOURCES})
      get_filename_component(name ${src} NAME_WE)
      add_executable(${name} ${src})
      target_link_libraries(${name} PRIVATE hapticrig_core benchmark::benchmark)
    endforeach()
  elseif(HR_BENCH_SOURCES)
    message(STATUS "Google Benchmark not found: benchmarks not built (apt-get install libbenchmark-dev)")
  endif()
endif()
