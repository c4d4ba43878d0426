add_executable(pattern_test pattern_test.cpp)
target_link_libraries(pattern_test PRIVATE handscan_pattern GTest::gtest_main handscan_warnings)
handscan_gtest(pattern_test unit)

add_executable(decode_test decode_test.cpp)
target_link_libraries(decode_test PRIVATE handscan_oneshot GTest::gtest_main handscan_warnings)
handscan_gtest(decode_test unit)

add_executable(range_mesh_test range_mesh_test.cpp)
target_link_libraries(range_mesh_test PRIVATE handscan_oneshot GTest::gtest_main handscan_warnings)
handscan_gtest(range_mesh_test unit)

add_executable(decode_steps_test decode_steps_test.cpp)
target_link_libraries(decode_steps_test PRIVATE handscan_oneshot GTest::gtest_main handscan_warnings)
handscan_gtest(decode_steps_test unit)
