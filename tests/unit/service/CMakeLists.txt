# The service's pure parts, without a rig: the control calls' request checks and mappings
# (daemon/service/requests.h), the cameras' rates (camera_rates.h), the control hold
# (control_hold.h), and how Status and the sessions are reported (status_parts.h).
handscan_test(requests_test unit SOURCES requests_test.cpp LIBS handscan_service GTest::gmock_main)
handscan_test(camera_rates_test unit SOURCES camera_rates_test.cpp LIBS handscan_service
  GTest::gtest_main)
handscan_test(control_hold_test unit SOURCES control_hold_test.cpp LIBS handscan_service
  GTest::gmock_main)
handscan_test(status_parts_test unit SOURCES status_parts_test.cpp LIBS handscan_service
  GTest::gtest_main)
