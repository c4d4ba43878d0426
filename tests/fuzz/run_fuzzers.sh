#!/usr/bin/env bash
# Runs libFuzzer targets for a set time each (`make fuzz`): the working corpus of each in
# WORK/<target>/corpus, seeded from tests/fuzz/corpus/<target>, crash, leak, timeout and OOM
# inputs in WORK/<target>/artifacts, libFuzzer's output in WORK/<target>/fuzz.log. Prints each
# target's executions per second and coverage (cov: edges, ft: features) from libFuzzer's final
# stats line, and exits 1 when any target found something.
#
#   run_fuzzers.sh BUILD_DIR WORK_DIR SECONDS PARALLEL TARGET...
set -uo pipefail

if [[ $# -lt 5 ]]; then
  echo "usage: $0 BUILD_DIR WORK_DIR SECONDS PARALLEL TARGET..." >&2
  exit 2
fi
build=$1 work=$2 seconds=$3 parallel=$4
shift 4
src=$(cd "$(dirname "$0")" && pwd)

run_one() {
  local t=$1 dir="$work/$1"
  mkdir -p "$dir/corpus" "$dir/artifacts"
  cp -n "$src/corpus/$t/"* "$dir/corpus/" 2>/dev/null || true
  # -malloc_limit_mb: one allocation above 512 MB is a finding (a count believed before it
  # was checked against the file); -timeout: an input that takes 25 s is one too.
  (cd "$dir" && "$build/tests/fuzz/$t" -max_total_time="$seconds" -rss_limit_mb=2048 \
    -malloc_limit_mb=512 -timeout=25 -print_final_stats=1 -artifact_prefix=artifacts/ \
    ${FUZZ_FLAGS:-} corpus >fuzz.log 2>&1)
  echo $? >"$dir/exit"
}

for t in "$@"; do rm -f "$work/$t/exit"; done
running=0
for t in "$@"; do
  if [[ ! -x "$build/tests/fuzz/$t" ]]; then
    echo "fuzz: $build/tests/fuzz/$t is not built" >&2
    exit 2
  fi
  echo "fuzz: $t for ${seconds}s"
  run_one "$t" &
  running=$((running + 1))
  if [[ $running -ge $parallel ]]; then
    wait -n
    running=$((running - 1))
  fi
done
wait

failed=0
printf '\n%-22s %10s %8s %8s %8s  %s\n' target exec/s cov ft corpus result
for t in "$@"; do
  dir="$work/$t" log="$work/$t/fuzz.log"
  # The last status line ("#N DONE cov: X ft: Y corp: Z/.. exec/s: E ...") and the final stats.
  status=$(grep -E '^#[0-9]+' "$log" | tail -1)
  cov=$(sed -nE 's/.* cov: ([0-9]+).*/\1/p' <<<"$status")
  ft=$(sed -nE 's/.* ft: ([0-9]+).*/\1/p' <<<"$status")
  corp=$(sed -nE 's/.* corp: ([0-9]+).*/\1/p' <<<"$status")
  eps=$(sed -nE 's/^stat::average_exec_per_sec: *([0-9]+).*/\1/p' "$log" | tail -1)
  rc=$(cat "$dir/exit" 2>/dev/null || echo 1)
  found=$(find "$dir/artifacts" -type f | wc -l)
  result=ok
  if [[ $rc -ne 0 || $found -gt 0 ]]; then
    result="FOUND $found input(s) in $dir/artifacts (exit $rc; see $log)"
    failed=1
  fi
  printf '%-22s %10s %8s %8s %8s  %s\n' "$t" "${eps:-?}" "${cov:-?}" "${ft:-?}" "${corp:-?}" \
    "$result"
done
exit $failed
