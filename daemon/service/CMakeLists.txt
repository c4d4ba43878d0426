# The gRPC service over the rig: tokens, the rig controller, the preflight, the server.
add_library(handscan_service
  tokens.cpp requests.cpp camera_rates.cpp control_hold.cpp status_parts.cpp rig_controller.cpp preflight.cpp
  result_encoding.cpp grpc_service.cpp)
handscan_unity(handscan_service 5)
target_include_directories(handscan_service PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(handscan_service PRIVATE HANDSCAN_VERSION="${PROJECT_VERSION}")
target_link_libraries(handscan_service
  PUBLIC handscan_daemon handscan_proto
  PRIVATE handscan_warnings handscan_oneshot spdlog::spdlog ${OpenCV_LIBS} ${GRPCPP_REFLECTION_LIBRARY} crypto)
