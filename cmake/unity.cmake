# Unity builds (CMake's UNITY_BUILD): a target's files compiled a batch at a time, so that the
# heavy headers they share (CLI11, gRPC and our stubs, OpenCV, Eigen) are parsed, and the
# templates they share instantiated and optimised, once per batch instead of once per file.
# -DHANDSCAN_UNITY=OFF compiles file by file (what a developer who edits one file wants, and
# the check that every file includes what it uses). Measured from fresh clones on the 2-core CI
# machine (make build, CI=true): the five targets below took 415 job-seconds file by file and
# 192 in batches, and the whole build 645 s and 576 s.
#
#   handscan_unity(<target> <batch size>)
option(HANDSCAN_UNITY "Compile the heaviest targets' files in batches (CMake unity builds)" ON)

function(handscan_unity target batch)
  if(HANDSCAN_UNITY)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${batch})
    # GCC takes a .cpp file included into a batch for a header, and warns of a class that holds
    # a type from that file's anonymous namespace (subobject-linkage): no fault in a .cpp file.
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      target_compile_options(${target} PRIVATE -Wno-subobject-linkage)
    endif()
  endif()
endfunction()
