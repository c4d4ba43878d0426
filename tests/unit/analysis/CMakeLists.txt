foreach(t pose_params_test point_triangle_test deformation_test ppp_test)
  handscan_test(${t} unit SOURCES ${t}.cpp LIBS handscan_analysis GTest::gtest_main)
endforeach()
handscan_test(study_test unit SOURCES study_test.cpp LIBS handscan_analysis GTest::gmock_main)
