# The suite in tiers, each test labelled with its tier (`ctest -L unit`):
#   unit         seconds each: no clip rendered, no server, socket or mount (`make check`)
#   integration  real programs (handscand, handscan, handscanctl), sockets, mounts, disks
#   slow         renders, calibrates or analyses a clip: a minute or more
# A test that must have the machine to itself (RUN_SERIAL: it times the daemon) is labelled
# <tier>-serial, so that `ctest -L serial` runs those alone and `ctest -LE serial` the rest;
# `make test` (tests/support/run_suite.sh) runs the serial ones first, as soon as the programs
# they need (the target tests_serial) are built, and compiles the rest of the suite in the CPU
# time they leave idle.
#
#   handscan_gtest(<target> <tier> [SERIAL] [TIMEOUT s] [PREFIX p] [FILTER f] [INPUTS Suite.Inputs])
#
# registers every gtest case of <target> with ctest, one process each. INPUTS names the suite's
# case that makes what all its cases read (tests/support/shared_inputs.h): ctest runs it once
# as a fixture before them, with the folder in HANDSCAN_TEST_INPUTS, and removes the folder
# after the last of them.
#
# The sanitizer builds (make tsan, make asan) run the same tests 3 to 10 times slower: their
# timeouts are scaled by HANDSCAN_TEST_TIMEOUT_SCALE (5 there, 1 in the Release build).
if(HANDSCAN_SANITIZE)
  set(HANDSCAN_TEST_TIMEOUT_SCALE 5)
else()
  set(HANDSCAN_TEST_TIMEOUT_SCALE 1)
endif()
function(handscan_timeout var seconds)
  math(EXPR scaled "${seconds} * ${HANDSCAN_TEST_TIMEOUT_SCALE}")
  set(${var} ${scaled} PARENT_SCOPE)
endfunction()

# Test programs are compiled at -Og in the Release build: the code they test, in the libraries,
# stays at -O3, and -Og takes about a third off a test file's compile time. The precompiled
# headers they reuse (below) are compiled with the same flag.
function(handscan_test_optimisation target)
  if(CMAKE_BUILD_TYPE STREQUAL "Release")
    target_compile_options(${target} PRIVATE -Og)
  endif()
endfunction()

# A tier's ctest COST: with -j, ctest starts the costliest ready test first. Without the timings
# of an earlier run (a fresh clone) the slow tier's renders then start first, beside each other,
# and the short unit tests fill the end instead of one long test running alone on two cores.
function(handscan_tier_cost var tier)
  if(tier MATCHES "^slow")
    set(${var} 30 PARENT_SCOPE)
  elseif(tier MATCHES "^integration")
    set(${var} 10 PARENT_SCOPE)
  else()
    set(${var} 1 PARENT_SCOPE)
  endif()
endfunction()

function(handscan_gtest target tier)
  cmake_parse_arguments(T "SERIAL" "TIMEOUT;PREFIX;FILTER;INPUTS" "" ${ARGN})
  if(NOT tier MATCHES "^(unit|integration|slow)$")
    message(FATAL_ERROR "handscan_gtest(${target}): tier '${tier}' is not unit, integration or slow")
  endif()
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 120)
  endif()
  handscan_timeout(T_TIMEOUT ${T_TIMEOUT})
  set(label ${tier})
  if(T_SERIAL)
    set(label ${tier}-serial)
    set_property(GLOBAL APPEND PROPERTY HANDSCAN_SERIAL_TARGETS ${target})
  endif()
  handscan_tier_cost(cost ${tier})
  set(props LABELS ${label} TIMEOUT ${T_TIMEOUT} COST ${cost})
  # The INPUTS case only renders what the others read: it runs beside other tests even in a
  # SERIAL suite (the suite's cases then run alone), and before the rest.
  set(input_props LABELS ${label} TIMEOUT ${T_TIMEOUT} COST 100)
  if(T_SERIAL)
    list(APPEND props RUN_SERIAL TRUE)
  endif()
  set(filter "${T_FILTER}")
  if(T_INPUTS)
    set(inputs ${CMAKE_CURRENT_BINARY_DIR}/${target}-inputs)
    if(filter MATCHES "^-")
      set(filter "${filter}:${T_INPUTS}")
    elseif(filter STREQUAL "")
      set(filter "-${T_INPUTS}")
    else()
      message(FATAL_ERROR "handscan_gtest(${target}): INPUTS with a positive FILTER")
    endif()
    add_test(NAME ${T_PREFIX}${T_INPUTS} COMMAND ${target} --gtest_filter=${T_INPUTS})
    add_test(NAME ${T_PREFIX}${T_INPUTS}.Removed COMMAND ${CMAKE_COMMAND} -E rm -rf ${inputs})
    set_tests_properties(${T_PREFIX}${T_INPUTS} PROPERTIES ${input_props}
      FIXTURES_SETUP ${target}_inputs
      ENVIRONMENT "HANDSCAN_TEST_INPUTS=${inputs};HANDSCAN_TEST_INPUTS_MAKE=1")
    set_tests_properties(${T_PREFIX}${T_INPUTS}.Removed PROPERTIES LABELS ${label}
      FIXTURES_CLEANUP ${target}_inputs)
    list(APPEND props FIXTURES_REQUIRED ${target}_inputs ENVIRONMENT HANDSCAN_TEST_INPUTS=${inputs})
  endif()
  set(discover DISCOVERY_TIMEOUT 60)
  if(T_PREFIX)
    list(APPEND discover TEST_PREFIX ${T_PREFIX})
  endif()
  if(NOT filter STREQUAL "")
    list(APPEND discover TEST_FILTER "${filter}")
  endif()
  gtest_discover_tests(${target} ${discover} PROPERTIES ${props})
endfunction()

#   handscan_test(<target> <tier> SOURCES f.cpp... LIBS lib... [INCLUDES dir...] [SYSTEM_INCLUDES dir...]
#                 [DEFINES d...] [DEPENDS target...] <handscan_gtest's options>)
#
# builds the gtest program <target> from SOURCES, linked with LIBS (GTest::gtest_main or
# GTest::gmock_main among them) and our warnings, DEPENDS built first (the programs it runs), and
# registers it with handscan_gtest. In a SERIAL suite, PARALLEL_CASES (a gtest filter, without
# FILTER or INPUTS) names the cases that time nothing: they run beside other tests, with the
# suite's other cases alone.
function(handscan_test target tier)
  cmake_parse_arguments(T "SERIAL" "TIMEOUT;PREFIX;FILTER;INPUTS;PARALLEL_CASES"
    "SOURCES;LIBS;INCLUDES;SYSTEM_INCLUDES;DEFINES;DEPENDS" ${ARGN})
  if(T_UNPARSED_ARGUMENTS)
    message(FATAL_ERROR "handscan_test(${target}): unknown arguments ${T_UNPARSED_ARGUMENTS}")
  endif()
  if(T_PARALLEL_CASES AND (NOT T_SERIAL OR T_FILTER OR T_INPUTS))
    message(FATAL_ERROR "handscan_test(${target}): PARALLEL_CASES needs SERIAL, no FILTER or INPUTS")
  endif()
  add_executable(${target} ${T_SOURCES})
  target_link_libraries(${target} PRIVATE ${T_LIBS} handscan_warnings)
  handscan_test_optimisation(${target})
  # The precompiled headers of one of the anchors below: the gRPC one for the service's and
  # handscanctl's tests.
  if(T_LIBS MATCHES "handscan_(service|ctl|ops)")
    handscan_pch_reuse(${target} handscan_pch_test_rpc)
  else()
    handscan_pch_reuse(${target} handscan_pch_test)
  endif()
  if(T_INCLUDES)
    target_include_directories(${target} PRIVATE ${T_INCLUDES})
  endif()
  if(T_SYSTEM_INCLUDES)
    target_include_directories(${target} SYSTEM PRIVATE ${T_SYSTEM_INCLUDES})
  endif()
  if(T_DEFINES)
    target_compile_definitions(${target} PRIVATE ${T_DEFINES})
  endif()
  if(T_DEPENDS)
    add_dependencies(${target} ${T_DEPENDS})
    if(T_SERIAL)
      set_property(GLOBAL APPEND PROPERTY HANDSCAN_SERIAL_TARGETS ${T_DEPENDS})
    endif()
  endif()
  set(options)
  if(T_SERIAL)
    list(APPEND options SERIAL)
  endif()
  foreach(key TIMEOUT PREFIX FILTER INPUTS)
    if(DEFINED T_${key})
      list(APPEND options ${key} "${T_${key}}")
    endif()
  endforeach()
  if(T_PARALLEL_CASES)
    handscan_gtest(${target} ${tier} ${options} FILTER "-${T_PARALLEL_CASES}")
    list(REMOVE_ITEM options SERIAL)
    handscan_gtest(${target} ${tier} ${options} FILTER "${T_PARALLEL_CASES}")
  else()
    handscan_gtest(${target} ${tier} ${options})
  endif()
endfunction()

# The precompiled headers that every handscan_test reuses (cmake/pch.cmake): gtest, gmock,
# nlohmann::json and the standard library, with Eigen and OpenCV's core or with gRPC and our stubs.
if(HANDSCAN_PCH_ACTIVE)
  add_library(handscan_pch_test OBJECT support/pch_anchor.cpp)
  target_link_libraries(handscan_pch_test PRIVATE GTest::gmock Eigen3::Eigen
    nlohmann_json::nlohmann_json handscan_warnings)
  target_include_directories(handscan_pch_test SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  handscan_test_optimisation(handscan_pch_test)
  handscan_pch(handscan_pch_test ${HANDSCAN_PCH_STD} ${HANDSCAN_PCH_GTEST} ${HANDSCAN_PCH_JSON}
    ${HANDSCAN_PCH_GEOMETRY})
  add_library(handscan_pch_test_rpc OBJECT support/pch_anchor.cpp)
  target_link_libraries(handscan_pch_test_rpc PRIVATE GTest::gmock handscan_proto
    nlohmann_json::nlohmann_json handscan_warnings)
  handscan_test_optimisation(handscan_pch_test_rpc)
  handscan_pch(handscan_pch_test_rpc ${HANDSCAN_PCH_STD} ${HANDSCAN_PCH_GTEST} ${HANDSCAN_PCH_JSON}
    ${HANDSCAN_PCH_RPC})
endif()

add_subdirectory(unit)
add_subdirectory(bench)
add_subdirectory(integration)
add_subdirectory(fuzz)
add_subdirectory(load)

# The Python client's session reader (clients/python/tests): stores written by hand, then a
# session handscand records from a tiny clip, compared with the C++ reader's export and
# `handscan session show`; and handscan.client (the gRPC stubs from build/python) against a
# fake server and against `handscand --listen`. Skips (passes) without numpy/lz4/PIL or
# before the tools can.
# One ctest per module (python.<module>), tier as for the C++ tests. test_cpp_compare checks
# that the daemon's pulses keep to their 10 Hz grid (within 1 ms on average, 50 ms each): the
# trigger thread is SCHED_FIFO as root, so it runs beside the other tests.
if(EXISTS /usr/bin/python3 AND TARGET handscan AND TARGET handscand)
  handscan_timeout(python_timeout 300)
  file(GLOB python_tests RELATIVE ${PROJECT_SOURCE_DIR}/clients/python/tests
       ${PROJECT_SOURCE_DIR}/clients/python/tests/test_*.py)
  foreach(file ${python_tests})
    string(REGEX REPLACE "^test_(.*)\\.py$" "\\1" module ${file})
    add_test(NAME python.${module}
             COMMAND /usr/bin/python3 -m unittest discover -s ${PROJECT_SOURCE_DIR}/clients/python/tests
                     -p ${file} -v)
    set_tests_properties(python.${module} PROPERTIES
      ENVIRONMENT "PYTHONPATH=${PROJECT_SOURCE_DIR}/clients/python:${HANDSCAN_PYTHON_STUBS};HANDSCAN=$<TARGET_FILE:handscan>;HANDSCAND=$<TARGET_FILE:handscand>;HANDSCAN_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
    if(module STREQUAL "cpp_compare")
      set(tier slow)
    elseif(module STREQUAL "client")
      set(tier integration)
    else()
      set(tier unit)
    endif()
    handscan_tier_cost(cost ${tier})
    set_tests_properties(python.${module} PROPERTIES TIMEOUT ${python_timeout} LABELS ${tier}
      COST ${cost})
  endforeach()
endif()

# Deployment: the systemd unit (systemd-analyze verify on the unit generated by
# cmake/install.cmake with ExecStart at the built handscand; skipped where systemd-analyze
# cannot run) and deploy/make-credentials.sh (certificates and tokens checked with openssl).
if(TARGET handscand)
  add_test(NAME systemd_verify
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/support/systemd_verify.sh
                   ${CMAKE_BINARY_DIR}/systemd/verify/handscand.service
                   ${CMAKE_BINARY_DIR}/systemd/handscand.service
                   ${PROJECT_SOURCE_DIR}/systemd/sysusers.d/handscan.conf)
  set_tests_properties(systemd_verify PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 60 LABELS integration)
endif()
add_test(NAME make_credentials
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/support/make_credentials_test.sh
                 ${PROJECT_SOURCE_DIR}/deploy/make-credentials.sh)
set_tests_properties(make_credentials PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120
  LABELS integration)

# The web page (tests/web/test_web_page.py): its security rules over HTTP, and the page in
# headless Chromium on the 39-camera sim rig recording at 30 Hz (skips without chromium,
# chromium-driver and python3-selenium); the browser's screenshot goes to build/web-page.png.
if(EXISTS /usr/bin/python3 AND TARGET handscand AND TARGET handscanctl AND TARGET handscan)
  set(web_env "HANDSCAND=$<TARGET_FILE:handscand>;HANDSCANCTL=$<TARGET_FILE:handscanctl>;HANDSCAN=$<TARGET_FILE:handscan>;MAKE_CREDENTIALS=${PROJECT_SOURCE_DIR}/deploy/make-credentials.sh;HANDSCAN_WEB_SCREENSHOT=${CMAKE_BINARY_DIR}/web-page.png")
  handscan_timeout(web_timeout 180)
  add_test(NAME web.security
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/web/test_web_page.py -v WebSecurity)
  add_test(NAME web.browser
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/web/test_web_page.py -v WebPageInBrowser)
  set_tests_properties(web.security PROPERTIES ENVIRONMENT "${web_env}" TIMEOUT ${web_timeout}
    LABELS integration COST 10)
  # Serial: it times a camera's FAIL on the page to 2 s while 39 cameras record.
  set_tests_properties(web.browser PROPERTIES ENVIRONMENT "${web_env}" TIMEOUT ${web_timeout}
    LABELS integration-serial RUN_SERIAL TRUE)
  set_property(GLOBAL APPEND PROPERTY HANDSCAN_SERIAL_TARGETS handscand handscanctl handscan
    handscan_python_stubs)
endif()

# The dependency rule: every #include of the tree against the table of docs/architecture.md.
if(EXISTS /usr/bin/python3)
  add_test(NAME include_rules
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/check_includes.py ${PROJECT_SOURCE_DIR})
  set_tests_properties(include_rules PROPERTIES TIMEOUT 60 LABELS unit)
endif()

# The tools the docs cite (tests/tools): compare_process.py here, check_pose_params.py on the
# analysis test's clip (tests/integration).
if(EXISTS /usr/bin/python3)
  add_test(NAME tools.compare_process
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/test_compare_process.py)
  set_tests_properties(tools.compare_process PROPERTIES TIMEOUT 60 LABELS unit)
  add_test(NAME tools.python_package
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/test_python_package.py)
  set_tests_properties(tools.python_package PROPERTIES TIMEOUT 120 LABELS integration)
  if(TARGET handscan)
    add_test(NAME tools.effects_table
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/test_effects_table.py)
    set_tests_properties(tools.effects_table PROPERTIES TIMEOUT 180 LABELS integration COST 10
      ENVIRONMENT "HANDSCAN=$<TARGET_FILE:handscan>")
  endif()
endif()

# Every path the README and docs/ name exists (the architecture map among them).
if(EXISTS /usr/bin/python3)
  file(GLOB handscan_docs RELATIVE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/docs/*.md)
  add_test(NAME doc_paths
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/check_doc_paths.py
                   ${PROJECT_SOURCE_DIR} README.md ${handscan_docs})
  set_tests_properties(doc_paths PROPERTIES TIMEOUT 60 LABELS unit)
endif()

# What the serial tests run (handscan_gtest's SERIAL, web.browser, load.quick): `make test`
# builds this first.
get_property(serial_targets GLOBAL PROPERTY HANDSCAN_SERIAL_TARGETS)
list(REMOVE_DUPLICATES serial_targets)
add_custom_target(tests_serial)
if(serial_targets)
  add_dependencies(tests_serial ${serial_targets})
endif()
