# The simulated rig: synthetic hand, rig layout, renderer and clip writer.
add_library(handscan_sim
  hand_geometry.cpp level_set_mesh.cpp skin.cpp motion.cpp rig_layout.cpp renderer.cpp clip.cpp
  truth_surface.cpp clip_truth.cpp oneshot_evaluation.cpp analysis_truth.cpp deformation_scene.cpp
  carving_scene.cpp calibration_clip.cpp)
target_include_directories(handscan_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(handscan_sim PRIVATE HANDSCAN_DATA_DIR="${HANDSCAN_DATA_DIR}"
  HANDSCAN_OPEN3D_SCRIPT="${PROJECT_SOURCE_DIR}/tests/bench/open3d_closest_points.py")
# UBSan (make asan, make fuzz): oneTBB's marker pointers in OpenVDB's accessor registry are not
# our misalignment (tests/ubsan-ignorelist.txt).
if(HANDSCAN_SANITIZE MATCHES "undefined" OR HANDSCAN_FUZZ)
  set_source_files_properties(level_set_mesh.cpp PROPERTIES COMPILE_OPTIONS
    "-fsanitize-ignorelist=${PROJECT_SOURCE_DIR}/tests/ubsan-ignorelist.txt")
endif()
target_link_libraries(handscan_sim
  PUBLIC handscan_core handscan_pattern handscan_markers handscan_oneshot handscan_analysis handscan_calibration ${OpenCV_LIBS}
  PRIVATE handscan_warnings handscan_openvdb embree TBB::tbb yaml-cpp spdlog::spdlog)

# The fake GigE Vision host behind `handscan simrig` (needs Aravis).
if(ARAVIS_FOUND)
  add_library(handscan_simrig fake_gige_host.cpp)
  target_include_directories(handscan_simrig PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(handscan_simrig PUBLIC handscan_devices PRIVATE PkgConfig::ARAVIS handscan_warnings)
endif()
