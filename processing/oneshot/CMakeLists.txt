add_subdirectory(pattern)

add_library(handscan_oneshot decode.cpp decode_steps.cpp range_mesh.cpp cross_check.cpp)
target_include_directories(handscan_oneshot PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_oneshot PUBLIC handscan_pattern handscan_core PRIVATE TBB::tbb handscan_warnings)
