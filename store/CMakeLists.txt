# The session store: records, segments, the set commit log, the writer and the readers
# (docs/session-format.md). Below the daemon and the clients; depends on core only,
# and on no image library (the images of a recording are recording/).
find_package(PkgConfig REQUIRED)
pkg_check_modules(LZ4 REQUIRED IMPORTED_TARGET liblz4)
add_library(handscan_store record.cpp layout.cpp writer.cpp reader.cpp manifest.cpp catalogue.cpp
  disk_bandwidth.cpp)
handscan_unity(handscan_store 4)
target_include_directories(handscan_store PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_store
  PUBLIC handscan_core nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE handscan_warnings PkgConfig::LZ4)
