add_library(handscan_daemon
  trigger_scheduler.cpp frame_set_assembler.cpp processing_graph.cpp result_bus.cpp
  session_recorder.cpp daemon_config.cpp rig_factory.cpp session.cpp marker_stage.cpp stages.cpp
  oneshot_stage.cpp)
handscan_unity(handscan_daemon 6)
target_include_directories(handscan_daemon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_daemon
  PUBLIC handscan_devices handscan_core handscan_store handscan_markers handscan_oneshot TBB::tbb nlohmann_json::nlohmann_json
  PRIVATE handscan_warnings yaml-cpp spdlog::spdlog ${OpenCV_LIBS})
if(TARGET handscan_gpiod)
  target_link_libraries(handscan_daemon PUBLIC handscan_gpiod)
endif()
if(TARGET handscan_aravis)
  target_link_libraries(handscan_daemon PUBLIC handscan_aravis)
endif()


# systemd notifications and the Prometheus metrics page (no gRPC service code).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/ops/CMakeLists.txt)
  add_subdirectory(ops)
endif()
# The gRPC service (Control, Monitor, Results) over the session and the rig.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/service/CMakeLists.txt)
  add_subdirectory(service)
endif()
# The rig's web page (a browser's view of the Status, previews and controls).
add_subdirectory(web)

add_executable(handscand main.cpp)
target_link_libraries(handscand PRIVATE handscan_service handscan_web handscan_ops handscan_daemon spdlog::spdlog
  handscan_warnings)
if(TARGET CLI11::CLI11)
  target_link_libraries(handscand PRIVATE CLI11::CLI11)
endif()
