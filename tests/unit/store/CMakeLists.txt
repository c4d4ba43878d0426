handscan_test(store_test unit SOURCES store_test.cpp
  LIBS handscan_store handscan_recording GTest::gmock_main)
handscan_test(power_cut_test unit SOURCES power_cut_test.cpp io_journal.cpp
  LIBS handscan_store GTest::gtest_main)
