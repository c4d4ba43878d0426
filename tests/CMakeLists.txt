add_subdirectory(unit)
add_subdirectory(bench)
add_subdirectory(integration)

# The Python client's session reader (clients/python/tests): stores written by hand, then a
# session handscand records from a tiny clip, compared with the C++ reader's export and
# `handscan session show`. Skips (passes) without numpy/lz4/PIL or before the tools can.
if(EXISTS /usr/bin/python3 AND TARGET handscan AND TARGET handscand)
  add_test(NAME python_session
           COMMAND /usr/bin/python3 -m unittest discover -s ${PROJECT_SOURCE_DIR}/clients/python/tests -v)
  set_tests_properties(python_session PROPERTIES
    ENVIRONMENT "PYTHONPATH=${PROJECT_SOURCE_DIR}/clients/python;HANDSCAN=$<TARGET_FILE:handscan>;HANDSCAND=$<TARGET_FILE:handscand>;HANDSCAN_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
    TIMEOUT 300 RUN_SERIAL TRUE)
endif()
