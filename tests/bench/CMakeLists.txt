add_executable(handscan_bench render_bench.cpp capture_bench.cpp marker_bench.cpp store_bench.cpp)
target_link_libraries(handscan_bench PRIVATE handscan_sim handscan_daemon handscan_markers handscan_oneshot handscan_store ${OpenCV_LIBS} TBB::tbb benchmark::benchmark handscan_warnings)
