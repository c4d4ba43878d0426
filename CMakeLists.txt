cmake_minimum_required(VERSION 3.25)
project(handscan VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(HANDSCAN_WERROR "Treat warnings in our code as errors (CI)" OFF)
option(HANDSCAN_BUILD_TESTS "Build unit tests and benchmarks" ON)

# Warnings for our targets only (third-party headers are SYSTEM includes).
add_library(handscan_warnings INTERFACE)
target_compile_options(handscan_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-missing-field-initializers)
if(HANDSCAN_WERROR)
  target_compile_options(handscan_warnings INTERFACE -Werror)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 CONFIG QUIET)
find_package(nlohmann_json 3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)

# OpenVDB: Debian's FindOpenVDB drags its own TBB/Boost modules; link the library directly.
find_path(OPENVDB_INCLUDE_DIR openvdb/openvdb.h REQUIRED)
find_library(OPENVDB_LIBRARY openvdb REQUIRED)
find_library(IMATH_LIBRARY NAMES Imath-3_1 Imath REQUIRED)
add_library(handscan_openvdb INTERFACE)
target_include_directories(handscan_openvdb SYSTEM INTERFACE ${OPENVDB_INCLUDE_DIR})
target_link_libraries(handscan_openvdb INTERFACE ${OPENVDB_LIBRARY} ${IMATH_LIBRARY} TBB::tbb)

set(HANDSCAN_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/drivers/sim/data)

add_subdirectory(processing)
add_subdirectory(drivers)
add_subdirectory(daemon)
add_subdirectory(clients)

if(HANDSCAN_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
  add_subdirectory(tests)
endif()
