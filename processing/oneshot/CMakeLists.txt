add_subdirectory(pattern)
