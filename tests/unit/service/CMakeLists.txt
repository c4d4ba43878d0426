# The control calls' request checks and mappings (daemon/service/requests.h), without a rig.
handscan_test(requests_test unit SOURCES requests_test.cpp LIBS handscan_service GTest::gmock_main)
