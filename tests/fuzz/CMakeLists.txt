# Fuzz targets of the parsers of outside input (README.md here). HANDSCAN_FUZZ (clang): each is
# a libFuzzer program under ASan and UBSan (`make fuzz`). Otherwise each target's source is
# built with replay_main.cpp into a program that runs it over corpus/<target>/ (the seeds and
# the crash inputs kept), a test `fuzz_replay.<target>` of the ordinary suite.
set(HANDSCAN_FUZZ_TARGETS
  fuzz_daemon_config fuzz_rig_yaml fuzz_hand_yaml fuzz_board_spec fuzz_record_header
  fuzz_commit_log fuzz_session_folder fuzz_ply fuzz_npy fuzz_c3d fuzz_rpc)

set(fuzz_libs_fuzz_daemon_config handscan_daemon)
set(fuzz_libs_fuzz_rig_yaml handscan_core)
set(fuzz_libs_fuzz_hand_yaml handscan_core)
set(fuzz_libs_fuzz_board_spec handscan_calibration)
set(fuzz_libs_fuzz_record_header handscan_store)
set(fuzz_libs_fuzz_commit_log handscan_store)
set(fuzz_libs_fuzz_session_folder handscan_recording)
set(fuzz_libs_fuzz_ply handscan_core)
set(fuzz_libs_fuzz_npy handscan_core)
set(fuzz_libs_fuzz_c3d handscan_markers)
set(fuzz_libs_fuzz_rpc handscan_service spdlog::spdlog)

foreach(t ${HANDSCAN_FUZZ_TARGETS})
  if(HANDSCAN_FUZZ)
    add_executable(${t} ${t}.cpp)
    target_link_options(${t} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(${t} ${t}.cpp replay_main.cpp)
    handscan_test_optimisation(${t})
  endif()
  target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR})
  target_include_directories(${t} SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_link_libraries(${t} PRIVATE ${fuzz_libs_${t}} handscan_warnings)
  set(corpus ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${t})
  if(HANDSCAN_FUZZ)
    # libFuzzer runs every input of the folder once, then stops.
    add_test(NAME fuzz_replay.${t} COMMAND ${t} -runs=0 -rss_limit_mb=2048 -malloc_limit_mb=512
                                               ${corpus})
  else()
    add_test(NAME fuzz_replay.${t} COMMAND ${t} ${corpus})
  endif()
  set_tests_properties(fuzz_replay.${t} PROPERTIES TIMEOUT 60 LABELS "fuzz;unit")
endforeach()
add_custom_target(handscan_fuzz_targets DEPENDS ${HANDSCAN_FUZZ_TARGETS})
