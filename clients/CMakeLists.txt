add_subdirectory(handscan)
