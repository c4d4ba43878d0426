add_executable(handscan_bench render_bench.cpp)
target_link_libraries(handscan_bench PRIVATE handscan_sim TBB::tbb benchmark::benchmark handscan_warnings)
