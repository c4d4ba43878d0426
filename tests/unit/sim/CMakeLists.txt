# Unit tests one process each; the clip tests share one rendered clip in a single process.
handscan_test(sim_test unit
  SOURCES hand_test.cpp motion_test.cpp render_test.cpp effects_test.cpp clip_test.cpp
          truth_surface_test.cpp skin_detail_test.cpp model_fit_test.cpp
  LIBS handscan_sim handscan_evaluation ${OpenCV_LIBS} GTest::gmock_main
  SYSTEM_INCLUDES ${OpenCV_INCLUDE_DIRS} FILTER "-SimClip.*")
add_test(NAME sim_clip COMMAND sim_test --gtest_filter=SimClip.*)
handscan_timeout(sim_clip_timeout 900)
set_tests_properties(sim_clip PROPERTIES TIMEOUT ${sim_clip_timeout} LABELS slow COST 30)
