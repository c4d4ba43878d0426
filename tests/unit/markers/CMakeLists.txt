add_executable(markers_test markers_test.cpp c3d_test.cpp)
target_link_libraries(markers_test PRIVATE handscan_markers ${OpenCV_LIBS} GTest::gtest_main handscan_warnings)
target_include_directories(markers_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
handscan_gtest(markers_test unit)
