handscan_test(core_test unit
  SOURCES calibration_test.cpp hand_model_test.cpp files_test.cpp partial_folder_test.cpp
          lens_test.cpp
  LIBS handscan_core ${OpenCV_LIBS} Ceres::ceres GTest::gmock_main
  SYSTEM_INCLUDES ${OpenCV_INCLUDE_DIRS})
