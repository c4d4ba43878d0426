# Precompiled headers (GCC builds; -DHANDSCAN_PCH=OFF turns them off, to check that every file
# includes what it uses). Where they pay, measured on a clean 2-core build (job times summed):
# the tests, one file each, reuse one of two anchors' headers (gtest, gmock, json, the standard
# library, with Eigen and OpenCV's core or with gRPC and our stubs; tests/CMakeLists.txt), which
# took their compile time from 478 s to 432 s; handscan and handscan_sim precompile their own
# (−10 s each). For the other libraries loading a large precompiled header cost as much as it
# saved (handscan_ctl and handscan_service were slower with one): most of their time is code
# generation, not parsing.
#
#   handscan_pch(<target> <header>...)     precompile these for <target>'s own files
#   handscan_pch_reuse(<target> <anchor>)  use <anchor>'s precompiled headers
option(HANDSCAN_PCH "Precompile the heavy third-party headers (GCC builds)" ON)
if(HANDSCAN_PCH AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(HANDSCAN_PCH_ACTIVE ON)
else()
  set(HANDSCAN_PCH_ACTIVE OFF)
endif()

set(HANDSCAN_PCH_STD <algorithm> <array> <atomic> <chrono> <cstdint> <filesystem> <functional>
  <map> <memory> <mutex> <optional> <string> <string_view> <thread> <vector>)
set(HANDSCAN_PCH_JSON <nlohmann/json.hpp>)
set(HANDSCAN_PCH_GEOMETRY <Eigen/Core> <Eigen/Geometry> <opencv2/core.hpp>)
set(HANDSCAN_PCH_RPC <grpcpp/grpcpp.h> <handscan/v1/control.grpc.pb.h>
  <handscan/v1/monitor.grpc.pb.h> <handscan/v1/results.grpc.pb.h> <handscan/v1/rig.pb.h>)
set(HANDSCAN_PCH_CLI <CLI/CLI.hpp>)
set(HANDSCAN_PCH_GTEST <gtest/gtest.h> <gmock/gmock.h>)

function(handscan_pch target)
  if(HANDSCAN_PCH_ACTIVE)
    target_precompile_headers(${target} PRIVATE ${ARGN})
  endif()
endfunction()

function(handscan_pch_reuse target anchor)
  if(HANDSCAN_PCH_ACTIVE)
    target_precompile_headers(${target} REUSE_FROM ${anchor})
  endif()
endfunction()
