# Cameras and trigger lines: the interfaces, the in-process simulated backends, the wire and
# software trigger lines. Real hardware backends are optional targets below.
add_library(handscan_devices
  camera/camera_device.cpp camera/sim/sim_camera.cpp camera/sim/sim_frame_source.cpp
  trigger/wire_trigger_line.cpp trigger/software_trigger_line.cpp)
target_include_directories(handscan_devices PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(handscan_devices SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(handscan_devices PUBLIC handscan_core ${OpenCV_LIBS} Threads::Threads
  PRIVATE handscan_warnings)

find_package(PkgConfig REQUIRED)
pkg_check_modules(GPIOD IMPORTED_TARGET libgpiod)
if(GPIOD_FOUND)
  add_library(handscan_gpiod trigger/gpiod/gpiod_trigger_line.cpp)
  target_include_directories(handscan_gpiod PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(handscan_gpiod PUBLIC PkgConfig::GPIOD PRIVATE handscan_warnings)
  target_compile_definitions(handscan_gpiod PUBLIC HANDSCAN_HAVE_GPIOD)
endif()

pkg_check_modules(ARAVIS IMPORTED_TARGET aravis-0.8)
if(ARAVIS_FOUND)
  add_library(handscan_aravis camera/aravis/aravis_camera.cpp)
  target_include_directories(handscan_aravis PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(handscan_aravis PUBLIC handscan_devices PRIVATE PkgConfig::ARAVIS spdlog::spdlog handscan_warnings)
  target_compile_definitions(handscan_aravis PUBLIC HANDSCAN_HAVE_ARAVIS)
endif()

