add_library(handscan_core calibration.cpp hand_model.cpp mesh.cpp npy.cpp frame.cpp partial_folder.cpp)
target_include_directories(handscan_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_core
  PUBLIC Eigen3::Eigen
  PRIVATE handscan_warnings ${OpenCV_LIBS} yaml-cpp Threads::Threads)
target_include_directories(handscan_core SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
