# handscanctl without a daemon: target parsing, the rate test's answer, exit codes and --json
# output against an in-process fake of the three services.
handscan_test(ctl_test unit SOURCES ctl_test.cpp LIBS handscan_ctl GTest::gmock_main)
