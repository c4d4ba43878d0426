add_executable(store_test store_test.cpp)
target_link_libraries(store_test PRIVATE handscan_store handscan_recording GTest::gmock_main handscan_warnings)
handscan_gtest(store_test unit)
