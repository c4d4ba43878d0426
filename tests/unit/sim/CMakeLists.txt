add_executable(sim_test hand_test.cpp motion_test.cpp render_test.cpp clip_test.cpp truth_surface_test.cpp)
target_link_libraries(sim_test PRIVATE handscan_sim ${OpenCV_LIBS} GTest::gmock_main handscan_warnings)
target_include_directories(sim_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# Unit tests one process each; the clip tests share one rendered clip in a single process.
handscan_gtest(sim_test unit FILTER "-SimClip.*")
add_test(NAME sim_clip COMMAND sim_test --gtest_filter=SimClip.*)
handscan_timeout(sim_clip_timeout 900)
set_tests_properties(sim_clip PROPERTIES TIMEOUT ${sim_clip_timeout} LABELS slow)

# The projector strobe end to end: an --unlit clip through sim cameras and a session.
add_executable(unlit_test unlit_test.cpp)
target_link_libraries(unlit_test PRIVATE handscan_sim handscan_daemon ${OpenCV_LIBS} GTest::gtest_main handscan_warnings)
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
