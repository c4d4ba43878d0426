add_executable(capture_test capture_test.cpp)
target_link_libraries(capture_test PRIVATE handscan_daemon GTest::gtest_main handscan_warnings)
handscan_gtest(capture_test integration TIMEOUT 120 SERIAL)

if(TARGET handscan_aravis AND TARGET handscan_simrig)
  add_executable(gige_test gige_test.cpp)
  target_link_libraries(gige_test PRIVATE handscan_daemon handscan_sim handscan_simrig GTest::gtest_main handscan_warnings)
  target_compile_definitions(gige_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
  add_dependencies(gige_test handscan)
  handscan_gtest(gige_test integration TIMEOUT 180 SERIAL)
endif()

# Recording on the simulated rig: the session store under live stages, kill -9 and repair, a
# disk that falls behind (real handscand processes for the last two).
add_executable(record_test record_test.cpp)
target_link_libraries(record_test PRIVATE handscan_daemon handscan_sim handscan_store ${OpenCV_LIBS} GTest::gtest_main handscan_warnings)
target_compile_definitions(record_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>"
  HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(record_test handscand)
handscan_gtest(record_test integration TIMEOUT 600 SERIAL INPUTS RecordTest.Inputs)

# handscand as a hostile user and machine would try it (bad names and configurations, lost
# frames, SIGSTOP, SIGHUP, a full tmpfs): real daemons on synthetic sim cameras, seconds each.
add_executable(hostile_test hostile_test.cpp)
target_link_libraries(hostile_test PRIVATE handscan_daemon handscan_store ${OpenCV_LIBS} GTest::gmock_main
  nlohmann_json::nlohmann_json handscan_warnings)
target_include_directories(hostile_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(hostile_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>")
add_dependencies(hostile_test handscand)
handscan_gtest(hostile_test integration TIMEOUT 300 SERIAL)

# The programs' command lines: exit codes and messages for bad options.
add_executable(cli_test cli_test.cpp)
target_link_libraries(cli_test PRIVATE GTest::gmock_main nlohmann_json::nlohmann_json handscan_warnings)
# For the trigger wire's datagram (header only) that the simrig test sends.
target_include_directories(cli_test PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(cli_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>"
  HANDSCAN_PATH="$<TARGET_FILE:handscan>" HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(cli_test handscand handscan)
handscan_gtest(cli_test integration)

# The gRPC service: a real server on a Unix socket and on TLS loopback; handscand under a fake
# systemd.
add_executable(service_test service_test.cpp)
target_link_libraries(service_test PRIVATE handscan_service handscan_sim GTest::gtest_main
  handscan_warnings)
target_compile_definitions(service_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>"
  HANDSCANCTL_PATH="$<TARGET_FILE:handscanctl>" HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(service_test handscand handscanctl)
handscan_gtest(service_test integration TIMEOUT 300 SERIAL INPUTS ServiceTest.Inputs)

# `handscan analyze` on a small simulated survey clip, through `handscan process` and from the
# truth (the Python report included).
add_executable(analysis_test analysis_test.cpp)
target_link_libraries(analysis_test PRIVATE handscan_analysis GTest::gmock_main
  nlohmann_json::nlohmann_json handscan_warnings)
target_compile_definitions(analysis_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>"
  HANDSCAN_BUILD_DIR="${CMAKE_BINARY_DIR}" HANDSCAN_CMAKE="${CMAKE_COMMAND}")
add_dependencies(analysis_test handscan handscand handscanctl)
handscan_gtest(analysis_test slow TIMEOUT 600 INPUTS Analyze.Inputs)
# numpy's Kabsch against the pose parameters of the suite's truth analysis (docs/analysis.md).
if(EXISTS /usr/bin/python3)
  set(analysis_inputs ${CMAKE_CURRENT_BINARY_DIR}/analysis_test-inputs/analysis_test)
  add_test(NAME tools.check_pose_params
           COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/tools/check_pose_params.py
                   ${analysis_inputs}/clip ${analysis_inputs}/truth)
  set_tests_properties(tools.check_pose_params PROPERTIES TIMEOUT 120 LABELS slow
    FIXTURES_REQUIRED analysis_test_inputs)
endif()

# handscan calibrate end to end, and the bumped-camera check.
add_executable(calibration_test calibration_test.cpp)
target_link_libraries(calibration_test PRIVATE handscan_calibration handscan_sim GTest::gmock_main
  nlohmann_json::nlohmann_json handscan_warnings)
target_compile_definitions(calibration_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
add_dependencies(calibration_test handscan)
handscan_gtest(calibration_test slow TIMEOUT 600 INPUTS Calibrate.Inputs)

# The projector strobe end to end: an --unlit clip through sim cameras and a session.
add_executable(unlit_test unlit_test.cpp)
target_link_libraries(unlit_test PRIVATE handscan_sim handscan_recording handscan_daemon ${OpenCV_LIBS} GTest::gtest_main handscan_warnings)
target_include_directories(unlit_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
handscan_gtest(unlit_test integration)

# The daemon's marker stage on a rendered clip.
add_executable(marker_session_test marker_session_test.cpp)
target_link_libraries(marker_session_test PRIVATE handscan_sim handscan_daemon handscan_store GTest::gtest_main handscan_warnings)
target_compile_definitions(marker_session_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
add_dependencies(marker_session_test handscan)
handscan_gtest(marker_session_test integration TIMEOUT 300)
add_executable(calibration_session_test calibration_session_test.cpp)
target_link_libraries(calibration_session_test PRIVATE handscan_sim handscan_calibration handscan_daemon handscan_store GTest::gtest_main handscan_warnings)
target_compile_definitions(calibration_session_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
add_dependencies(calibration_session_test handscan)
handscan_gtest(calibration_session_test slow TIMEOUT 300)
