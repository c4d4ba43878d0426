add_subdirectory(core)
add_subdirectory(oneshot)
add_subdirectory(markers)
add_subdirectory(analysis)
