# The trigger scheduler's CPU-hold tests hold CPUs with SCHED_FIFO spinners: run alone, so that
# neither holds the other's standby nor another test's trigger thread.
handscan_test(daemon_test unit SOURCES pipeline_parts_test.cpp trigger_scheduler_test.cpp
  LIBS handscan_daemon ${OpenCV_LIBS} GTest::gmock_main FILTER "-TriggerScheduler.*Held*")
handscan_gtest(daemon_test unit SERIAL FILTER "TriggerScheduler.*Held*")

if(TARGET handscan_gpiod)
  handscan_test(gpiod_test unit SOURCES gpiod_test.cpp LIBS handscan_gpiod GTest::gmock_main)
endif()

if(TARGET handscan_ops)
  # Prefixed so that `ctest -R ops` runs them all.
  handscan_test(ops_test unit SOURCES ops_test.cpp
    LIBS handscan_ops handscan_httplib GTest::gmock_main PREFIX ops.)
endif()
