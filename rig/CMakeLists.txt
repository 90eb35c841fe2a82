# The rig's wire protocol and the reference firmware's portable logic live
# here as plain C, compiled into both the host library and the firmware.
file(GLOB_RECURSE HR_RIG_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/protocol/*.c)
if(HR_RIG_SOURCES)
  add_library(hapticrig_protocol STATIC ${HR_RIG_SOURCES})
  target_include_directories(hapticrig_protocol PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/protocol/include)
else()
  add_library(hapticrig_protocol INTERFACE)
endif()
file(GLOB HR_FIRMWARE_CMAKE CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/firmware/CMakeLists.txt)
if(HR_FIRMWARE_CMAKE)
  add_subdirectory(firmware)
endif()
