handscan_test(markers_test unit SOURCES markers_test.cpp c3d_test.cpp
  LIBS handscan_markers ${OpenCV_LIBS} GTest::gtest_main SYSTEM_INCLUDES ${OpenCV_INCLUDE_DIRS})
