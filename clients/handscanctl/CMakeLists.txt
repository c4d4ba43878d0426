# handscanctl: the operator's gRPC client. The work (connection, commands, rendering) is in
# handscan_ctl, which tests/unit/ctl calls; main.cpp only finds the terminal.
add_library(handscan_ctl STATIC
  target.cpp connection.cpp errors.cpp json.cpp format.cpp render.cpp requests.cpp interrupt.cpp
  session_wait.cpp ratetest.cpp commands.cpp status_commands.cpp control_commands.cpp
  session_commands.cpp watch_commands.cpp fetch_commands.cpp check_commands.cpp)
handscan_unity(handscan_ctl 6)
target_include_directories(handscan_ctl PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_ctl PUBLIC handscan_proto nlohmann_json::nlohmann_json Threads::Threads
                      PRIVATE handscan_warnings)
if(TARGET CLI11::CLI11)
  target_link_libraries(handscan_ctl PUBLIC CLI11::CLI11)
endif()
target_compile_definitions(handscan_ctl PRIVATE HANDSCANCTL_VERSION="${PROJECT_VERSION}")

add_executable(handscanctl main.cpp)
target_link_libraries(handscanctl PRIVATE handscan_ctl handscan_warnings)
install(TARGETS handscanctl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
