add_executable(core_test calibration_test.cpp hand_model_test.cpp files_test.cpp partial_folder_test.cpp
  lens_test.cpp)
target_link_libraries(core_test PRIVATE handscan_core ${OpenCV_LIBS} Ceres::ceres GTest::gmock_main handscan_warnings)
target_include_directories(core_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
handscan_gtest(core_test unit)
