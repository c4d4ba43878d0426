add_executable(sim_test hand_test.cpp motion_test.cpp render_test.cpp clip_test.cpp truth_surface_test.cpp)
target_link_libraries(sim_test PRIVATE handscan_sim ${OpenCV_LIBS} GTest::gmock_main handscan_warnings)
target_include_directories(sim_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# Unit tests one process each; the clip tests share one rendered clip in a single process.
gtest_discover_tests(sim_test DISCOVERY_TIMEOUT 60 TEST_FILTER "-SimClip.*")
add_test(NAME sim_clip COMMAND sim_test --gtest_filter=SimClip.*)
set_tests_properties(sim_clip PROPERTIES TIMEOUT 900)

# The projector strobe end to end: an --unlit clip through sim cameras and a session.
add_executable(unlit_test unlit_test.cpp)
target_link_libraries(unlit_test PRIVATE handscan_sim handscan_daemon ${OpenCV_LIBS} GTest::gtest_main handscan_warnings)
target_include_directories(unlit_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
gtest_discover_tests(unlit_test DISCOVERY_TIMEOUT 60)

# The daemon's marker stage on a rendered clip.
add_executable(marker_session_test marker_session_test.cpp)
target_link_libraries(marker_session_test PRIVATE handscan_sim handscan_daemon handscan_store GTest::gtest_main handscan_warnings)
target_compile_definitions(marker_session_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
add_dependencies(marker_session_test handscan)
gtest_discover_tests(marker_session_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
add_executable(calibration_session_test calibration_session_test.cpp)
target_link_libraries(calibration_session_test PRIVATE handscan_sim handscan_calibration handscan_daemon handscan_store GTest::gtest_main handscan_warnings)
target_compile_definitions(calibration_session_test PRIVATE HANDSCAN_PATH="$<TARGET_FILE:handscan>")
add_dependencies(calibration_session_test handscan)
gtest_discover_tests(calibration_session_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
