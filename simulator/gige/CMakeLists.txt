# The fake GigE Vision host behind `handscan simrig` (needs Aravis): ArvGvFakeCameras on
# loopback filled from a clip, each pulse latched and answered with its own time.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS IMPORTED_TARGET aravis-0.8)
if(ARAVIS_FOUND)
  add_library(handscan_simrig fake_gige_host.cpp)
  target_include_directories(handscan_simrig PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(handscan_simrig PUBLIC handscan_devices PRIVATE PkgConfig::ARAVIS handscan_warnings)
endif()
