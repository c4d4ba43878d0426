add_executable(sim_test hand_test.cpp motion_test.cpp render_test.cpp clip_test.cpp truth_surface_test.cpp)
target_link_libraries(sim_test PRIVATE handscan_sim handscan_evaluation ${OpenCV_LIBS} GTest::gmock_main handscan_warnings)
target_include_directories(sim_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
# Unit tests one process each; the clip tests share one rendered clip in a single process.
handscan_gtest(sim_test unit FILTER "-SimClip.*")
add_test(NAME sim_clip COMMAND sim_test --gtest_filter=SimClip.*)
handscan_timeout(sim_clip_timeout 900)
set_tests_properties(sim_clip PROPERTIES TIMEOUT ${sim_clip_timeout} LABELS slow)
