# The control calls' request checks and mappings (daemon/service/requests.h), without a rig.
add_executable(requests_test requests_test.cpp)
target_link_libraries(requests_test PRIVATE handscan_service GTest::gmock_main handscan_warnings)
handscan_gtest(requests_test unit)
