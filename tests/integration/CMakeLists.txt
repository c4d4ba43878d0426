add_executable(capture_test capture_test.cpp)
target_link_libraries(capture_test PRIVATE handscan_daemon GTest::gtest_main handscan_warnings)
gtest_discover_tests(capture_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 RUN_SERIAL TRUE)
