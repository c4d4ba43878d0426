handscan_test(pattern_test unit SOURCES pattern_test.cpp LIBS handscan_pattern GTest::gtest_main)
foreach(t decode_test range_mesh_test decode_steps_test)
  handscan_test(${t} unit SOURCES ${t}.cpp LIBS handscan_oneshot GTest::gtest_main)
endforeach()
