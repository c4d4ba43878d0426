add_executable(daemon_test pipeline_parts_test.cpp)
target_link_libraries(daemon_test PRIVATE handscan_daemon ${OpenCV_LIBS} GTest::gmock_main handscan_warnings)
handscan_gtest(daemon_test unit)

if(TARGET handscan_gpiod)
  add_executable(gpiod_test gpiod_test.cpp)
  target_link_libraries(gpiod_test PRIVATE handscan_gpiod GTest::gmock_main handscan_warnings)
  handscan_gtest(gpiod_test unit)
endif()

if(TARGET handscan_ops)
  add_executable(ops_test ops_test.cpp)
  target_link_libraries(ops_test PRIVATE handscan_ops handscan_httplib GTest::gmock_main handscan_warnings)
  # Prefixed so that `ctest -R ops` runs them all.
  handscan_gtest(ops_test unit PREFIX ops.)
endif()
