#!/usr/bin/env bash
# ctest systemd_verify: `systemd-analyze verify` on the unit that starts the built daemon, which
# must print nothing (an unknown key, a bad value or a missing binary is only a warning to
# systemd); the installed unit must differ from it in ExecStart only; the sysusers.d file must
# make the user and group handscan. Exits 77 (skipped) where systemd-analyze is missing or
# cannot run (some containers).
#   systemd_verify.sh VERIFY_UNIT INSTALL_UNIT SYSUSERS_CONF
set -euo pipefail

verify_unit="$1"
install_unit="$2"
sysusers_conf="$3"

command -v systemd-analyze >/dev/null || {
  echo "SKIP: systemd-analyze not installed"
  exit 77
}
for f in "$verify_unit" "$install_unit" "$sysusers_conf"; do
  [[ -f "$f" ]] || {
    echo "FAIL: $f: missing (re-run cmake)"
    exit 1
  }
done
work="$(mktemp -d /tmp/handscan-systemd-verify.XXXXXX)"
trap 'rm -rf "$work"' EXIT

# Can it run here at all? A trivial unit must verify silently.
cat >"$work/probe.service" <<'EOF'
[Unit]
Description=probe
[Service]
Type=oneshot
ExecStart=/bin/true
EOF
if ! systemd-analyze verify "$work/probe.service" >"$work/probe.out" 2>&1 || [[ -s "$work/probe.out" ]]; then
  echo "SKIP: systemd-analyze verify does not work here:"
  cat "$work/probe.out"
  exit 77
fi

exec_start="$(sed -n 's/^ExecStart=\([^ ]*\).*/\1/p' "$verify_unit")"
[[ -x "$exec_start" ]] || {
  echo "FAIL: $exec_start: not built (cmake --build build --target handscand)"
  exit 1
}

failures=0
# verify wants the unit's own name; the copy in $work keeps the checks away from the build tree.
cp "$verify_unit" "$work/handscand.service"
if systemd-analyze verify "$work/handscand.service" >"$work/verify.out" 2>&1 && [[ ! -s "$work/verify.out" ]]; then
  echo "ok: systemd-analyze verify handscand.service: no warnings"
else
  echo "FAIL: systemd-analyze verify handscand.service:"
  cat "$work/verify.out"
  failures=$((failures + 1))
fi

if diff <(grep -v '^ExecStart=' "$verify_unit") <(grep -v '^ExecStart=' "$install_unit") >"$work/diff.out"; then
  echo "ok: the installed unit differs in ExecStart only ($(grep '^ExecStart=' "$install_unit"))"
else
  echo "FAIL: the installed unit differs from the verified one beyond ExecStart:"
  cat "$work/diff.out"
  failures=$((failures + 1))
fi

for key in Type=notify WatchdogSec=10 User=handscan RuntimeDirectory=handscan \
  StateDirectory=handscan ProtectSystem=strict; do
  grep -qx "$key" "$verify_unit" || {
    echo "FAIL: handscand.service: no line $key"
    failures=$((failures + 1))
  }
done

# The offline security report, for the log (not a pass/fail criterion).
systemd-analyze security --offline=yes "$work/handscand.service" 2>/dev/null | tail -1 || true

if command -v systemd-sysusers >/dev/null; then
  mkdir -p "$work/root/etc"
  if systemd-sysusers --root="$work/root" "$sysusers_conf" >"$work/sysusers.out" 2>&1 &&
    grep -q '^handscan:x:[0-9]*:[0-9]*:.*:/var/lib/handscan:/usr/sbin/nologin$' "$work/root/etc/passwd" &&
    grep -q '^handscan:x:[0-9]*:' "$work/root/etc/group"; then
    echo "ok: sysusers.d/handscan.conf makes the user and group handscan"
  else
    echo "FAIL: systemd-sysusers $sysusers_conf:"
    cat "$work/sysusers.out" "$work/root/etc/passwd" "$work/root/etc/group" 2>/dev/null || true
    failures=$((failures + 1))
  fi
fi

exit $((failures > 0))
