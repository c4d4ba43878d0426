add_executable(handscan_bench render_bench.cpp capture_bench.cpp marker_bench.cpp store_bench.cpp)
target_link_libraries(handscan_bench PRIVATE handscan_sim handscan_daemon handscan_service handscan_markers handscan_oneshot handscan_store ${OpenCV_LIBS} TBB::tbb benchmark::benchmark handscan_warnings)

# The analysis stages beside their baselines (analysis_bench.cpp). CGAL (header-only, Debian's
# libcgal-dev) is an anchor of this benchmark only, never part of the product; without it the
# CGAL benchmark skips.
find_package(CGAL QUIET)
add_executable(handscan_analysis_bench analysis_bench.cpp)
target_link_libraries(handscan_analysis_bench PRIVATE handscan_benchlib handscan_sim handscan_analysis TBB::tbb benchmark::benchmark handscan_warnings)
if(CGAL_FOUND)
  target_link_libraries(handscan_analysis_bench PRIVATE CGAL::CGAL)
  target_compile_definitions(handscan_analysis_bench PRIVATE HANDSCAN_HAVE_CGAL)
endif()
