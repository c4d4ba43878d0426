# Benchmark inputs and loads shared by `handscan bench` and tests/bench: the carving and
# deformation scenes (synthetic hands at the paper's scale, and the Open3D reference's script),
# and the paced load of the session store.
add_library(handscan_benchlib carving_scene.cpp deformation_scene.cpp paced_feed.cpp)
target_include_directories(handscan_benchlib PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(handscan_benchlib PRIVATE
  HANDSCAN_OPEN3D_SCRIPT="${PROJECT_SOURCE_DIR}/tests/bench/open3d_closest_points.py")
target_link_libraries(handscan_benchlib
  PUBLIC handscan_sim handscan_analysis handscan_store handscan_core
  PRIVATE handscan_warnings nlohmann_json::nlohmann_json Threads::Threads)
