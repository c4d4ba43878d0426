#!/usr/bin/env bash
# make test: the whole suite, in the order that keeps both cores busy.
#
#   tests/support/run_suite.sh BUILD_DIR JOBS [IDLE_COMMAND]
#
# 1. builds what the serial tests run (the target tests_serial: the daemon, the tools and the
#    serial suites' programs);
# 2. runs the serial tests (`ctest -L serial`: each alone, as they time the daemon) while the
#    rest of the suite compiles beside them under SCHED_IDLE and the idle I/O class, which give
#    way at once to any test that wants the CPU or the disk;
# 3. once that build is done, starts IDLE_COMMAND the same way, if given (.ci/run's TSan
#    build), and runs the other tests (`ctest -LE serial`, JOBS at a time);
# 4. waits for IDLE_COMMAND. The exit status is the first failure's: the build, the serial
#    tests, the others, then IDLE_COMMAND. Both ctest runs go on whatever the other did.
# Without a way to lower its priority (no chrt or ionice), the background work runs as is.
set -uo pipefail
if [[ $# -lt 2 || $# -gt 3 ]]; then
  echo "usage: $0 BUILD_DIR JOBS [IDLE_COMMAND]" >&2
  exit 2
fi
build=$1 jobs=$2 idle_command=${3:-}
ctest_args=(--output-on-failure -j "$jobs" --timeout 900)

idle=()
if chrt --idle 0 true 2>/dev/null; then idle+=(chrt --idle 0); fi
if ionice -c 3 true 2>/dev/null; then idle+=(ionice -c 3); fi

cmake --build "$build" -j "$jobs" --target tests_serial || exit

rest_log=$build/build-rest.log
# The rest of the build, then IDLE_COMMAND; the rest's status goes to a file the moment it is
# known, so that the other tests start while IDLE_COMMAND still runs.
rest_status=$build/build-rest.status
rm -f "$rest_status"
(
  "${idle[@]}" cmake --build "$build" -j "$jobs" >"$rest_log" 2>&1
  echo $? >"$rest_status"
  if [[ -n $idle_command ]]; then
    "${idle[@]}" bash -c "$idle_command"
  fi
) &
background=$!

t0=$SECONDS
(cd "$build" && ctest "${ctest_args[@]}" -L serial)
serial=$?
t1=$SECONDS

while [[ ! -s $rest_status ]]; do
  if ! kill -0 "$background" 2>/dev/null && [[ ! -s $rest_status ]]; then
    echo "run_suite: the background build ended without a status" >&2
    exit 1
  fi
  sleep 1
done
t2=$SECONDS
if [[ $(cat "$rest_status") != 0 ]]; then
  echo "run_suite: the build of the rest of the suite failed ($rest_log):" >&2
  tail -n 50 "$rest_log" >&2
  wait "$background"
  exit 1
fi

(cd "$build" && ctest "${ctest_args[@]}" -LE serial)
others=$?
t3=$SECONDS

wait "$background"
idle_status=$?
echo "run_suite: serial tests $((t1 - t0)) s, waiting for the build $((t2 - t1)) s, the other" \
  "tests $((t3 - t2)) s"
for status in "$serial" "$others"; do
  [[ $status -eq 0 ]] || exit "$status"
done
if [[ $idle_status -ne 0 ]]; then
  echo "run_suite: '$idle_command' failed (status $idle_status)" >&2
  exit "$idle_status"
fi
