add_library(handscan_markers
  detect.cpp
  triangulate.cpp
  rigid_fit.cpp
  labeller.cpp
  marker_pipeline.cpp
  c3d.cpp
  marker_tables.cpp
)
target_include_directories(handscan_markers PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_markers PUBLIC handscan_core TBB::tbb PRIVATE handscan_warnings)
