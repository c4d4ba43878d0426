foreach(t charuco_test rig_solver_test projector_solver_test)
  handscan_test(${t} unit SOURCES ${t}.cpp
    LIBS handscan_calibration handscan_sim GTest::gmock_main)
endforeach()
