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
set(HANDSCAN_SANITIZE "" CACHE STRING "Build with a sanitizer: thread, address or undefined")
if(HANDSCAN_SANITIZE)
  # Line tables are all a sanitizer's report needs (a file and line in every frame); clang's
  # full debug information made the sanitizer builds slower to compile and to link.
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    set(sanitize_debug -gline-tables-only)
  else()
    set(sanitize_debug -g)
  endif()
  add_compile_options(-fsanitize=${HANDSCAN_SANITIZE} ${sanitize_debug} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${HANDSCAN_SANITIZE})
  # A UBSan report fails the test that caused it instead of scrolling past (`make asan`).
  if(HANDSCAN_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
endif()
# libFuzzer targets of the parsers of outside input (tests/fuzz, `make fuzz`): all our code is
# instrumented for coverage and checked by ASan and UBSan; only the fuzz targets link libFuzzer's
# main (-fsanitize=fuzzer), so the libraries stay ordinary ones.
option(HANDSCAN_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only)" OFF)
if(HANDSCAN_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "HANDSCAN_FUZZ: libFuzzer needs clang (got ${CMAKE_CXX_COMPILER_ID}); "
                        "configure with CC=clang CXX=clang++")
  endif()
  if(HANDSCAN_SANITIZE)
    message(FATAL_ERROR "HANDSCAN_FUZZ: already builds with address,undefined; "
                        "leave HANDSCAN_SANITIZE empty (got '${HANDSCAN_SANITIZE}')")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -g -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# Warnings for our targets only (third-party headers are SYSTEM includes).
add_library(handscan_warnings INTERFACE)
target_compile_options(handscan_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-missing-field-initializers)
if(HANDSCAN_WERROR)
  target_compile_options(handscan_warnings INTERFACE -Werror)
endif()
# Clang checks the locking rules written into the code (core/mutex.h: ABSL_GUARDED_BY and
# friends); a broken rule is an error in every clang build (make tsan, make asan, make fuzz).
if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  target_compile_options(handscan_warnings INTERFACE -Wthread-safety -Werror=thread-safety)
endif()
include(cmake/pch.cmake)
include(cmake/unity.cmake)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d aruco)
find_package(Ceres 2 REQUIRED)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 CONFIG QUIET)
find_package(nlohmann_json 3 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
# gRPC and protobuf through pkg-config (Debian ships no protobuf CMake package); the code
# generators from protobuf-compiler and protobuf-compiler-grpc.
find_package(PkgConfig REQUIRED)
pkg_check_modules(GRPCPP REQUIRED IMPORTED_TARGET grpc++ protobuf)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
find_library(GRPCPP_REFLECTION_LIBRARY grpc++_reflection REQUIRED)
find_program(PROTOC protoc REQUIRED)
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin REQUIRED)
find_path(HTTPLIB_INCLUDE_DIR httplib.h REQUIRED)
include(GNUInstallDirs)
set(HANDSCAN_PYTHON_INSTALL_DIR lib/python3/dist-packages CACHE STRING
    "Where `make install` puts the Python package (relative to the prefix)")

# OpenVDB: Debian's FindOpenVDB drags its own TBB/Boost modules; link the library directly.
find_path(OPENVDB_INCLUDE_DIR openvdb/openvdb.h REQUIRED)
find_library(OPENVDB_LIBRARY openvdb REQUIRED)
find_library(IMATH_LIBRARY NAMES Imath-3_1 Imath REQUIRED)
add_library(handscan_openvdb INTERFACE)
target_include_directories(handscan_openvdb SYSTEM INTERFACE ${OPENVDB_INCLUDE_DIR})
target_link_libraries(handscan_openvdb INTERFACE ${OPENVDB_LIBRARY} ${IMATH_LIBRARY} TBB::tbb)

set(HANDSCAN_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/simulator/data)

add_subdirectory(proto)
add_subdirectory(core)
add_subdirectory(processing)
add_subdirectory(store)
add_subdirectory(recording)
add_subdirectory(drivers)
add_subdirectory(simulator)
add_subdirectory(evaluation)
add_subdirectory(bench)
add_subdirectory(daemon)
add_subdirectory(clients)

if(HANDSCAN_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
  add_subdirectory(tests)  # tests/fuzz among them
elseif(HANDSCAN_FUZZ)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()
include(cmake/install.cmake)
