# CMake toolchain file for Debian's AVR cross toolchain (gcc-avr, binutils-avr,
# avr-libc): bare-metal AVR, no OS, static ELF output.
#   cmake -S rig/firmware/avr32u4 -B build/avr \
#         -DCMAKE_TOOLCHAIN_FILE=rig/firmware/avr32u4/toolchain-avr.cmake
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR avr)
find_program(AVR_GCC avr-gcc REQUIRED)
find_program(AVR_OBJCOPY avr-objcopy REQUIRED)
find_program(AVR_SIZE avr-size REQUIRED)
set(CMAKE_C_COMPILER ${AVR_GCC})
set(CMAKE_ASM_COMPILER ${AVR_GCC})
# A bare-metal compiler cannot link a test program without the MCU's startup
# files: check the compiler with a static library instead.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
