add_executable(daemon_test pipeline_parts_test.cpp)
target_link_libraries(daemon_test PRIVATE handscan_daemon ${OpenCV_LIBS} GTest::gmock_main handscan_warnings)
target_compile_definitions(daemon_test PRIVATE HANDSCAND_PATH="$<TARGET_FILE:handscand>")
add_dependencies(daemon_test handscand)
gtest_discover_tests(daemon_test DISCOVERY_TIMEOUT 60)

if(TARGET handscan_gpiod)
  add_executable(gpiod_test gpiod_test.cpp)
  target_link_libraries(gpiod_test PRIVATE handscan_gpiod GTest::gmock_main handscan_warnings)
  gtest_discover_tests(gpiod_test DISCOVERY_TIMEOUT 60)
endif()

if(TARGET handscan_ops)
  add_executable(ops_test ops_test.cpp)
  target_link_libraries(ops_test PRIVATE handscan_ops handscan_httplib GTest::gmock_main handscan_warnings)
  # Prefixed so that `ctest -R ops` runs them all.
  gtest_discover_tests(ops_test TEST_PREFIX ops. DISCOVERY_TIMEOUT 60)
endif()
