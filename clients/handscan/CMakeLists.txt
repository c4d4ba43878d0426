add_executable(handscan main.cpp sim_command.cpp bench_command.cpp record_bench.cpp process_command.cpp
  analyze_command.cpp calibrate_command.cpp python_report.cpp)
handscan_unity(handscan 6)
target_link_libraries(handscan PRIVATE handscan_sim handscan_evaluation handscan_benchlib handscan_recording handscan_daemon handscan_store handscan_markers handscan_oneshot handscan_analysis handscan_calibration handscan_warnings spdlog::spdlog)
# `handscan analyze` draws its figures with the Python package of this tree.
target_compile_definitions(handscan PRIVATE
  HANDSCAN_PYTHON_SOURCE_DIR="${PROJECT_SOURCE_DIR}/clients/python")
# `handscan bench deformation`: the deformation stage beside Open3D (tests/bench/open3d_closest_points.py).
target_sources(handscan PRIVATE deformation_bench.cpp)
target_link_libraries(handscan PRIVATE TBB::tbb)
# Offline reading of recordings (recording/recording.h): export, session repair and show.
target_sources(handscan PRIVATE export_command.cpp session_command.cpp)
if(TARGET CLI11::CLI11)
  target_link_libraries(handscan PRIVATE CLI11::CLI11)
endif()
if(TARGET handscan_simrig)
  target_sources(handscan PRIVATE simrig_command.cpp)
  target_link_libraries(handscan PRIVATE handscan_simrig)
  target_compile_definitions(handscan PRIVATE HANDSCAN_HAVE_SIMRIG)
endif()
handscan_pch(handscan ${HANDSCAN_PCH_STD} ${HANDSCAN_PCH_JSON} ${HANDSCAN_PCH_CLI} ${HANDSCAN_PCH_GEOMETRY} <spdlog/spdlog.h>)
