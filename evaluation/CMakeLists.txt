# Results scored against a simulated clip's truth (namespace sim): TruthSurface (a point's
# distance to a view's truth depth map), ClipTruth and the marker scores, the one-shot scores,
# the truth study and the analysis' truth score. Reads clips; renders nothing.
add_library(handscan_evaluation truth_surface.cpp clip_truth.cpp oneshot_evaluation.cpp analysis_truth.cpp
  model_fit.cpp)
target_include_directories(handscan_evaluation PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_evaluation
  PUBLIC handscan_sim handscan_core handscan_markers handscan_oneshot handscan_analysis ${OpenCV_LIBS}
  PRIVATE handscan_warnings TBB::tbb yaml-cpp)
