handscan_test(capture_test integration SOURCES capture_test.cpp
  LIBS handscan_daemon GTest::gtest_main TIMEOUT 120 SERIAL)

if(TARGET handscan_aravis AND TARGET handscan_simrig)
  handscan_test(gige_test integration SOURCES gige_test.cpp
    LIBS handscan_daemon handscan_sim handscan_simrig GTest::gtest_main
    DEFINES HANDSCAN_PATH="$<TARGET_FILE:handscan>" DEPENDS handscan TIMEOUT 180 SERIAL
    # A camera that dies waits out Aravis's heartbeat (10 s) and counts no rate.
    PARALLEL_CASES "GigE.AStockFakeCameraThatDies*:GigE.LoopbackAddresses*")
endif()

# Recording on the simulated rig: the session store under live stages, kill -9 and repair, a
# disk that falls behind (real handscand processes for the last two).
handscan_test(record_test integration SOURCES record_test.cpp
  LIBS handscan_daemon handscan_sim handscan_store ${OpenCV_LIBS} GTest::gtest_main
  DEFINES HANDSCAND_PATH="$<TARGET_FILE:handscand>" HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  DEPENDS handscand TIMEOUT 600 SERIAL INPUTS RecordTest.Inputs)

# The crash loop (issue 24): handscand recording the sim rig, killed with SIGKILL at a random
# moment and restarted, HANDSCAN_CRASH_LOOPS times (3 here; `make crash-loop` runs 100).
handscan_test(crash_loop_test integration SOURCES crash_loop_test.cpp
  LIBS handscan_sim handscan_store ${OpenCV_LIBS} GTest::gtest_main
  DEFINES HANDSCAND_PATH="$<TARGET_FILE:handscand>" HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  DEPENDS handscand TIMEOUT 300 SERIAL INPUTS CrashLoopTest.Inputs)

# handscand as a hostile user and machine would try it (bad names and configurations, lost
# frames, SIGSTOP, SIGHUP, a full tmpfs): real daemons on synthetic sim cameras, seconds each.
handscan_test(hostile_test integration SOURCES hostile_test.cpp
  LIBS handscan_daemon handscan_store ${OpenCV_LIBS} GTest::gmock_main nlohmann_json::nlohmann_json
  INCLUDES ${PROJECT_SOURCE_DIR} DEFINES HANDSCAND_PATH="$<TARGET_FILE:handscand>"
  DEPENDS handscand TIMEOUT 300 SERIAL
  # What a full disk, a bad name or configuration does times nothing; the frames lost, SIGSTOP
  # and SIGHUP cases keep their deadlines alone.
  PARALLEL_CASES "HostileTest.AFullDisk*:HostileTest.AnEmptySessionName*:HostileTest.ALongOrControl*:HostileTest.Configurations*:HostileTest.AClipFrame*:HostileTest.AWireTrigger*")

# The programs' command lines: exit codes and messages for bad options.
# INCLUDES: for the trigger wire's datagram (header only) that the simrig test sends.
handscan_test(cli_test integration SOURCES cli_test.cpp
  LIBS GTest::gmock_main nlohmann_json::nlohmann_json yaml-cpp INCLUDES ${PROJECT_SOURCE_DIR}
  DEFINES HANDSCAND_PATH="$<TARGET_FILE:handscand>" HANDSCAN_PATH="$<TARGET_FILE:handscan>"
          HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  DEPENDS handscand handscan)

# The gRPC service: a real server on a Unix socket and on TLS loopback; handscand under a fake
# systemd.
handscan_test(service_test integration SOURCES service_test.cpp
  LIBS handscan_service handscan_sim GTest::gtest_main
  DEFINES HANDSCAND_PATH="$<TARGET_FILE:handscand>" HANDSCANCTL_PATH="$<TARGET_FILE:handscanctl>"
          HANDSCAN_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  DEPENDS handscand handscanctl TIMEOUT 300 SERIAL INPUTS ServiceTest.Inputs)

# `handscan analyze` on a small simulated survey clip, through `handscan process` and from the
# truth (the Python report included).
handscan_test(analysis_test slow SOURCES analysis_test.cpp
  LIBS handscan_analysis GTest::gmock_main nlohmann_json::nlohmann_json
  DEFINES HANDSCAN_PATH="$<TARGET_FILE:handscan>" HANDSCAN_BUILD_DIR="${CMAKE_BINARY_DIR}"
          HANDSCAN_CMAKE="${CMAKE_COMMAND}"
  DEPENDS handscan handscand handscanctl TIMEOUT 600 INPUTS Analyze.Inputs)
# numpy's Kabsch against the pose parameters of the suite's truth analysis (docs/analysis.md).
if(EXISTS /usr/bin/python3)
  set(analysis_inputs ${CMAKE_CURRENT_BINARY_DIR}/analysis_test-inputs/analysis_test)
  add_test(NAME tools.check_pose_params
           COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/tools/check_pose_params.py
                   ${analysis_inputs}/clip ${analysis_inputs}/truth)
  set_tests_properties(tools.check_pose_params PROPERTIES TIMEOUT 120 LABELS slow COST 30
    FIXTURES_REQUIRED analysis_test_inputs)
endif()

# handscan calibrate end to end (on a clip, and on a session the daemon recorded from it), and
# the bumped-camera check.
handscan_test(calibration_test slow SOURCES calibration_test.cpp
  LIBS handscan_calibration handscan_sim handscan_daemon handscan_store GTest::gmock_main
       nlohmann_json::nlohmann_json
  DEFINES HANDSCAN_PATH="$<TARGET_FILE:handscan>"
  DEPENDS handscan TIMEOUT 600 INPUTS Calibrate.Inputs)

# The projector strobe end to end: an --unlit clip through sim cameras and a session.
handscan_test(unlit_test integration SOURCES unlit_test.cpp
  LIBS handscan_sim handscan_recording handscan_daemon ${OpenCV_LIBS} GTest::gtest_main
  SYSTEM_INCLUDES ${OpenCV_INCLUDE_DIRS})

# The daemon's marker stage on a rendered clip.
handscan_test(marker_session_test integration SOURCES marker_session_test.cpp
  LIBS handscan_sim handscan_daemon handscan_store GTest::gtest_main
  DEFINES HANDSCAN_PATH="$<TARGET_FILE:handscan>" DEPENDS handscan TIMEOUT 300)
