add_subdirectory(handscan)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/handscanctl/CMakeLists.txt)
  add_subdirectory(handscanctl)
endif()
