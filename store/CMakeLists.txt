# The session store: records, segments, the set commit log, the writer and the readers
# (docs/session-format.md). Below the daemon and the clients; depends on processing/core only.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
add_library(handscan_store record.cpp layout.cpp writer.cpp reader.cpp recording.cpp)
target_include_directories(handscan_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_store
  PUBLIC handscan_core nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE handscan_warnings PkgConfig::LZ4)
# recording.cpp: clips and sessions read offline as cv::Mat images (OpenCV in its header).
target_link_libraries(handscan_store PUBLIC ${OpenCV_LIBS} PRIVATE TBB::tbb yaml-cpp)
# Measuring the store: the disk anchor and a paced load (`handscan bench record`).
target_sources(handscan_store PRIVATE disk_bandwidth.cpp paced_feed.cpp)
