# systemd notifications (READY, STATUS, watchdog) and the Prometheus metrics page: what the
# daemon tells the machine it runs on. No gRPC service code here, only the Status message.
#
# Debian's cpp-httplib is a compiled library (libcpp-httplib.so) built with OpenSSL, zlib and
# brotli support; its header changes its classes' layout with those macros, so everything
# that includes httplib.h takes them from pkg-config through handscan_httplib.
pkg_check_modules(CPPHTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(handscan_httplib INTERFACE)
target_include_directories(handscan_httplib SYSTEM INTERFACE ${HTTPLIB_INCLUDE_DIR})
target_link_libraries(handscan_httplib INTERFACE PkgConfig::CPPHTTPLIB Threads::Threads)

add_library(handscan_ops systemd_notify.cpp metrics_page.cpp)
target_include_directories(handscan_ops PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(handscan_ops
  PUBLIC handscan_proto PkgConfig::SYSTEMD Threads::Threads
  PRIVATE handscan_httplib spdlog::spdlog handscan_warnings)
