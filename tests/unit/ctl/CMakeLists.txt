# handscanctl without a daemon: target parsing, the rate test's answer, exit codes and --json
# output against an in-process fake of the three services.
add_executable(ctl_test ctl_test.cpp)
target_link_libraries(ctl_test PRIVATE handscan_ctl GTest::gmock_main handscan_warnings)
handscan_gtest(ctl_test unit)
