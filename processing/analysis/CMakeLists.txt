# The analysis of a recorded study (docs/analysis.md): pose parameters, and to come, PPP
# carving, deformation, statistics.
add_library(handscan_analysis pose_params.cpp point_triangle.cpp deformation.cpp study.cpp ppp.cpp analysis.cpp analysis_io.cpp compare.cpp)
target_include_directories(handscan_analysis PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_analysis PUBLIC handscan_core handscan_markers handscan_oneshot
  nlohmann_json::nlohmann_json
  PRIVATE handscan_warnings embree TBB::tbb ${OpenCV_LIBS})
