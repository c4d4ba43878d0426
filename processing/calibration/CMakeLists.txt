# Rig calibration (docs/calibration.md): ChArUco boards, their detection, per-camera
# intrinsics and the bundle adjustment of the whole rig.
add_library(handscan_calibration board.cpp rig_solver.cpp capture.cpp rig_compare.cpp record.cpp bump_check.cpp projector_solver.cpp)
target_include_directories(handscan_calibration PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_calibration PUBLIC handscan_core handscan_recording handscan_markers handscan_oneshot nlohmann_json::nlohmann_json ${OpenCV_LIBS}
  PRIVATE handscan_warnings Ceres::ceres TBB::tbb yaml-cpp)
