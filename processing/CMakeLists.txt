add_subdirectory(oneshot)
add_subdirectory(markers)
add_subdirectory(analysis)
add_subdirectory(calibration)
