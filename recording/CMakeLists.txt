# A recording read offline, clip or session alike (store::Recording): its cameras, its frame
# sets with their causes of loss, and each set's frames as cv::Mat images. What every command of
# the offline tool and calibration read through; the store below it uses no image library.
add_library(handscan_recording recording.cpp)
target_include_directories(handscan_recording PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_recording
  PUBLIC handscan_store handscan_core ${OpenCV_LIBS}
  PRIVATE handscan_warnings TBB::tbb yaml-cpp)
