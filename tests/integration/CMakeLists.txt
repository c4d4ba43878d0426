add_executable(capture_test capture_test.cpp)
target_link_libraries(capture_test PRIVATE handscan_daemon GTest::gtest_main handscan_warnings)
gtest_discover_tests(capture_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 RUN_SERIAL TRUE)

if(TARGET handscan_aravis AND TARGET handscan_simrig)
  add_executable(gige_test gige_test.cpp)
  target_link_libraries(gige_test PRIVATE handscan_daemon handscan_sim handscan_simrig GTest::gtest_main handscan_warnings)
  target_compile_definitions(gige_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
  add_dependencies(gige_test handscan)
  gtest_discover_tests(gige_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 180 RUN_SERIAL TRUE)
endif()

# Recording on the simulated rig: the session store under live stages, kill -9 and repair, a
# disk that falls behind (real handscand processes for the last two).
add_executable(record_test record_test.cpp)
target_link_libraries(record_test PRIVATE handscan_daemon handscan_sim handscan_store ${OpenCV_LIBS} GTest::gtest_main handscan_warnings)
target_compile_definitions(record_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>"
  HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(record_test handscand)
gtest_discover_tests(record_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)

# handscand as a hostile user and machine would try it (bad names and configurations, lost
# frames, SIGSTOP, SIGHUP, a full tmpfs): real daemons on synthetic sim cameras, seconds each.
add_executable(hostile_test hostile_test.cpp)
target_link_libraries(hostile_test PRIVATE handscan_daemon handscan_store ${OpenCV_LIBS} GTest::gmock_main
  nlohmann_json::nlohmann_json handscan_warnings)
target_include_directories(hostile_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(hostile_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>")
add_dependencies(hostile_test handscand)
gtest_discover_tests(hostile_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)

# The programs' command lines: exit codes and messages for bad options.
add_executable(cli_test cli_test.cpp)
target_link_libraries(cli_test PRIVATE GTest::gmock_main nlohmann_json::nlohmann_json handscan_warnings)
# For the trigger wire's datagram (header only) that the simrig test sends.
target_include_directories(cli_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(cli_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>"
  HANDSCAN_PATH="$<TARGET_FILE:handscan>" HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(cli_test handscand handscan)
gtest_discover_tests(cli_test DISCOVERY_TIMEOUT 60)

# The gRPC service: a real server on a Unix socket and on TLS loopback; handscand under a fake
# systemd.
add_executable(service_test service_test.cpp)
target_link_libraries(service_test PRIVATE handscan_service handscan_sim GTest::gtest_main
  handscan_warnings)
target_compile_definitions(service_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>"
  HANDSCANCTL_PATH="$<TARGET_FILE:handscanctl>" HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(service_test handscand handscanctl)
gtest_discover_tests(service_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)

# `handscan analyze` on a small simulated survey clip, through `handscan process` and from the
# truth (the Python report included).
add_executable(analysis_test analysis_test.cpp)
target_link_libraries(analysis_test PRIVATE handscan_analysis GTest::gmock_main
  nlohmann_json::nlohmann_json handscan_warnings)
target_compile_definitions(analysis_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
add_dependencies(analysis_test handscan)
gtest_discover_tests(analysis_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# handscan calibrate end to end, and the bumped-camera check.
add_executable(calibration_test calibration_test.cpp)
target_link_libraries(calibration_test PRIVATE handscan_calibration handscan_sim GTest::gmock_main
  nlohmann_json::nlohmann_json handscan_warnings)
target_compile_definitions(calibration_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
add_dependencies(calibration_test handscan)
gtest_discover_tests(calibration_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
