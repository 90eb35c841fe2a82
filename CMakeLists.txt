cmake_minimum_required(VERSION 3.18)
# One version source: pyproject.toml's [project] version (python/hapticrig/version.py reads
# the same line; scikit-build-core passes it as SKBUILD_PROJECT_VERSION).
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" _hapticrig_version_line
     REGEX "^version = \"[0-9]+\\.[0-9]+\\.[0-9]+\"$" LIMIT_COUNT 1)
string(REGEX REPLACE "^version = \"([0-9.]+)\"$" "\\1" _hapticrig_version "${_hapticrig_version_line}")
if(NOT _hapticrig_version)
  message(FATAL_ERROR "pyproject.toml has no 'version = \"X.Y.Z\"' line; it is the one version source")
endif()
project(hapticrig VERSION ${_hapticrig_version} LANGUAGES C CXX)

# Options ------------------------------------------------------------------
# The Python extension is built when scikit-build-core drives the build
# (SKBUILD is set) or when asked for explicitly.
if(DEFINED SKBUILD)
  set(_hr_python_default ON)
else()
  set(_hr_python_default OFF)
endif()
option(HAPTICRIG_BUILD_PYTHON "Build the hapticrig._core pybind11 extension" ${_hr_python_default})
option(HAPTICRIG_BUILD_TESTS "Build the GoogleTest suite (registered with ctest)" ON)
option(HAPTICRIG_BUILD_BENCHMARKS "Build Google Benchmark programs" ON)
option(HAPTICRIG_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 11)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

add_compile_options(-Wall -Wextra)
if(HAPTICRIG_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  # Eigen stops trusting glibc's 16-byte malloc alignment under __SANITIZE_ADDRESS__
  # and switches to its offset "handmade" aligned malloc; Debian's Ceres (built
  # without ASan) then frees, with plain free(), Eigen storage our instrumented code
  # allocated (ASan: bad-free 16 bytes inside the block, in Ceres' covariance of the
  # structured fit). ASan's malloc is 16-byte aligned too, so keep Eigen on plain
  # malloc/free, as both sides are outside the sanitizer build.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()

# Dependencies: Debian 12 packages --------------------------------------------
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)  # SHA-256 of the gains envelope (libssl-dev)
find_package(PkgConfig REQUIRED)
pkg_check_modules(HIDAPI REQUIRED IMPORTED_TARGET hidapi-hidraw)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)

add_subdirectory(rig)
add_subdirectory(cpp)

if(HAPTICRIG_BUILD_TESTS)
  find_package(GTest)
  if(GTest_FOUND)
    enable_testing()
    add_subdirectory(tests)
  else()
    message(STATUS "GoogleTest not found: C++ tests are not built (apt-get install libgtest-dev)")
  endif()
endif()

# The wheel carries the calibration models so `hapticrig --device phantom`
# works from any directory.
if(HAPTICRIG_BUILD_PYTHON)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/calibration/ DESTINATION hapticrig/calibration
          FILES_MATCHING PATTERN "*.json" PATTERN "*.toml")
endif()
