# The simulator (namespace sim): the synthetic hand (data/hand-geometry.yaml, level-set meshing,
# skinning and deformation, motion scripts), the rig layout, the Embree renderer and the clip
# writers (ordinary and calibration clips). What scores results against a clip's truth is in
# evaluation/; the fake GigE Vision host in gige/.
add_library(handscan_sim
  hand_geometry.cpp level_set_mesh.cpp skin.cpp motion.cpp rig_layout.cpp renderer.cpp effects.cpp skin_detail.cpp clip.cpp
  calibration_clip.cpp)
target_include_directories(handscan_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(handscan_sim PRIVATE HANDSCAN_DATA_DIR="${HANDSCAN_DATA_DIR}")
# UBSan (make asan, make fuzz): oneTBB's marker pointers in OpenVDB's accessor registry are not
# our misalignment (tests/ubsan-ignorelist.txt).
if(HANDSCAN_SANITIZE MATCHES "undefined" OR HANDSCAN_FUZZ)
  set_source_files_properties(level_set_mesh.cpp PROPERTIES COMPILE_OPTIONS
    "-fsanitize-ignorelist=${PROJECT_SOURCE_DIR}/tests/ubsan-ignorelist.txt")
endif()
target_link_libraries(handscan_sim
  PUBLIC handscan_core handscan_pattern handscan_calibration ${OpenCV_LIBS}
  PRIVATE handscan_warnings handscan_openvdb embree TBB::tbb yaml-cpp spdlog::spdlog)

add_subdirectory(gige)
handscan_pch(handscan_sim ${HANDSCAN_PCH_STD} ${HANDSCAN_PCH_GEOMETRY} <opencv2/imgproc.hpp> <yaml-cpp/yaml.h> <tbb/parallel_for.h>)
