handscan_test(store_test unit SOURCES store_test.cpp
  LIBS handscan_store handscan_recording GTest::gmock_main)
