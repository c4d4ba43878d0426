# Clients that misbehave (tests/load/misbehaving_clients.py, issue 24): handscand recording the
# 39-camera sim rig at 30 Hz while viewers of every kind watch, streams are dropped abruptly,
# invalid and unauthenticated calls flood both ports and one client opens streams until refused;
# it fails on a frame set lost, the daemon down, threads or fds left behind, a call accepted or
# answered unclearly, a limit not enforced or a client locked out. load.quick is its short
# version (10 viewers for 5 s, 20 disconnects, 5 s of bad calls, the stream limits, a third of
# the settling waits); the full run (50 viewers, 60 s) is
# `tests/load/misbehaving_clients.py --build build`. Its figures go to build/load-quick.json. Skips (77) without gRPC for Python or the generated stubs.
# Serial: it measures the daemon's CPU and times the page's answers on a 2-core machine.
if(EXISTS /usr/bin/python3 AND TARGET handscand AND TARGET handscan)
  handscan_timeout(load_timeout 300)
  add_test(NAME load.quick
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/misbehaving_clients.py --quick
                   --json ${CMAKE_BINARY_DIR}/load-quick.json)
  set_tests_properties(load.quick PROPERTIES
    ENVIRONMENT "PYTHONPATH=${PROJECT_SOURCE_DIR}/clients/python:${HANDSCAN_PYTHON_STUBS};HANDSCAND=$<TARGET_FILE:handscand>;HANDSCAN=$<TARGET_FILE:handscan>;MAKE_CREDENTIALS=${PROJECT_SOURCE_DIR}/deploy/make-credentials.sh"
    TIMEOUT ${load_timeout} RUN_SERIAL TRUE SKIP_RETURN_CODE 77 LABELS integration-serial)
  set_property(GLOBAL APPEND PROPERTY HANDSCAN_SERIAL_TARGETS handscand handscan
    handscan_python_stubs)
endif()
