# `cmake --install`: the programs, the systemd unit and its companions, the example
# configurations and deploy/make-credentials.sh (systemd/README.md says what each one does).
# Included at the end of the top-level CMakeLists.txt, once every target exists.
#
# Paths follow GNUInstallDirs: with the default prefix /usr/local the configuration goes to
# /usr/local/etc/handscan; -DCMAKE_INSTALL_PREFIX=/usr (or -DCMAKE_INSTALL_SYSCONFDIR=/etc) puts
# it in /etc/handscan. The unit names the installed binary and configuration, so it always
# matches the prefix it was configured for.
set(HANDSCAN_SYSTEMD_UNIT_DIR lib/systemd/system CACHE STRING
    "Where the systemd unit goes (relative to the prefix, or absolute)")
set(HANDSCAN_SYSUSERS_DIR lib/sysusers.d CACHE STRING
    "Where the sysusers.d file (user and group handscan) goes (relative to the prefix, or absolute)")
set(HANDSCAN_SYSCTL_DIR lib/sysctl.d CACHE STRING
    "Where the sysctl.d file (socket buffers) goes (relative to the prefix, or absolute)")
set(HANDSCAN_CONFIG_FILE ${CMAKE_INSTALL_FULL_SYSCONFDIR}/handscan/handscand.yaml)

# The unit to install (build/systemd/handscand.service) ...
set(HANDSCAND_EXEC ${CMAKE_INSTALL_FULL_BINDIR}/handscand)
configure_file(${PROJECT_SOURCE_DIR}/systemd/handscand.service.in
               ${CMAKE_BINARY_DIR}/systemd/handscand.service @ONLY)
# ... and the same unit starting the built daemon (build/systemd/verify/handscand.service):
# `systemd-analyze verify` checks that ExecStart's binary exists (ctest systemd_verify).
if(TARGET handscand)
  set(HANDSCAND_EXEC "$<TARGET_FILE:handscand>")
  configure_file(${PROJECT_SOURCE_DIR}/systemd/handscand.service.in
                 ${CMAKE_BINARY_DIR}/systemd/verify/handscand.service.in @ONLY)
  file(GENERATE OUTPUT ${CMAKE_BINARY_DIR}/systemd/verify/handscand.service
       INPUT ${CMAKE_BINARY_DIR}/systemd/verify/handscand.service.in)
endif()
unset(HANDSCAND_EXEC)

foreach(program handscand handscan handscanctl)
  if(TARGET ${program})
    install(TARGETS ${program} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endif()
endforeach()

install(FILES ${CMAKE_BINARY_DIR}/systemd/handscand.service
        DESTINATION ${HANDSCAN_SYSTEMD_UNIT_DIR})
install(FILES ${PROJECT_SOURCE_DIR}/systemd/sysusers.d/handscan.conf
        DESTINATION ${HANDSCAN_SYSUSERS_DIR})
install(FILES ${PROJECT_SOURCE_DIR}/systemd/sysctl.d/60-handscan.conf
        DESTINATION ${HANDSCAN_SYSCTL_DIR})
# The configurations go where the unit looks (CMAKE_INSTALL_FULL_SYSCONFDIR: /etc for the prefix
# /usr), relative to the prefix when that is where it lies (so that --prefix works), and never
# over an edited copy: a rig's configuration (its cameras) outlives a reinstall. A changed
# example is installed beside it as NAME.new.
if(CMAKE_INSTALL_FULL_SYSCONFDIR STREQUAL "${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_SYSCONFDIR}")
  set(handscan_etc ${CMAKE_INSTALL_SYSCONFDIR}/handscan)
else()
  set(handscan_etc ${CMAKE_INSTALL_FULL_SYSCONFDIR}/handscan)
endif()
foreach(config handscand.yaml sim-rig.yaml)
  install(CODE "set(handscan_src \"${PROJECT_SOURCE_DIR}/deploy/${config}\")
                set(handscan_etc \"${handscan_etc}\")")
  install(CODE [[
    if(NOT IS_ABSOLUTE "${handscan_etc}")
      set(handscan_etc "${CMAKE_INSTALL_PREFIX}/${handscan_etc}")
    endif()
    get_filename_component(handscan_name "${handscan_src}" NAME)
    set(handscan_dst "$ENV{DESTDIR}${handscan_etc}/${handscan_name}")
    if(NOT EXISTS "${handscan_dst}")
      file(INSTALL "${handscan_src}" DESTINATION "${handscan_etc}")  # it adds DESTDIR itself
    else()
      file(SHA256 "${handscan_src}" handscan_new)
      file(SHA256 "${handscan_dst}" handscan_old)
      if(handscan_new STREQUAL handscan_old)
        message(STATUS "Up-to-date: ${handscan_dst}")
      else()
        file(COPY_FILE "${handscan_src}" "${handscan_dst}.new")
        list(APPEND CMAKE_INSTALL_MANIFEST_FILES "${handscan_dst}.new")
        message(STATUS "Kept: ${handscan_dst} (it differs from the example, installed as "
                       "${handscan_name}.new)")
      endif()
    endif()
  ]])
endforeach()
install(PROGRAMS ${PROJECT_SOURCE_DIR}/deploy/make-credentials.sh
        DESTINATION ${CMAKE_INSTALL_DATADIR}/handscan)

# The Python package whole (clients/python/handscan: the readers, the client, the reports) with
# the gRPC stubs the build generated (build/python/handscan/v1), in <prefix>/share/handscan/python:
# the installed `handscan analyze` and `calibrate` draw their reports from it
# (clients/handscan/python_report.cpp); numpy users put it on PYTHONPATH, or install
# clients/python with pip (pyproject.toml).
install(DIRECTORY ${PROJECT_SOURCE_DIR}/clients/python/handscan
        DESTINATION ${CMAKE_INSTALL_DATADIR}/handscan/python
        PATTERN __pycache__ EXCLUDE)
if(DEFINED HANDSCAN_PYTHON_STUBS)
  install(DIRECTORY ${HANDSCAN_PYTHON_STUBS}/handscan/v1
          DESTINATION ${CMAKE_INSTALL_DATADIR}/handscan/python/handscan
          PATTERN __pycache__ EXCLUDE)
endif()
