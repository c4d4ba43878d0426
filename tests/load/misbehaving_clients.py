#!/usr/bin/python3
"""Clients that misbehave (issue 24): handscand records 39 sim cameras at 30 Hz while its
clients do what real ones get wrong; every phase reports the frame sets the session lost.

  1. viewers      N viewers for S s (WatchStatus at 10 Hz, WatchResults, a camera's preview
                  every 0.5 s, web page viewers: event stream + every thumbnail each 0.5 s; of
                  50: 15/10/10/15), against the same session's S s without viewers just before.
  2. disconnects  streams dropped abruptly, 200 times (cancelled, channel closed, the socket
                  closed unread or reset); the daemon's threads and fds must come back (+5).
  3. bad calls    ~1,000 invalid or unauthenticated calls a second for 30 s (no token, a wrong
                  token, a viewer calling Control, malformed arguments, garbage bytes on the
                  gRPC socket and the web port); each must get a clear error.
  4. stream limit one client opens WatchStatus streams without reading until refused, then a
                  second viewer, then the operators; then /api/events streams until 503, then
                  idle connections and slow request bodies on the web port; other clients
                  must still be served.

Files: harness.py (the daemon, /proc, the session's counters, checks), wire.py (raw HTTP/2 and
sockets), viewers.py, disconnects.py, bad_calls.py, stream_limit.py (the phases).

A set is lost when it is partial, dropped by the store or its trigger deadline was missed:
the difference of the session's counters (Status) over the phase, and at the end the final
SessionInfo and manifest.json. The daemon's CPU (cores, /proc/PID/stat), RSS (VmRSS), threads
and open fds are sampled throughout.

  tests/load/misbehaving_clients.py --build build [--viewers 50] [--seconds 60]
      [--phases 1,2,3,4] [--quick] [--json out.json]

The daemon runs with service.max_streams 64 (--max-streams): the default 16 leaves viewers 12
gRPC streams, fewer than the 25 of phase 1's mix. The summary goes to stdout, progress to
stderr. Exit status 0 when every check passed (no frame set lost in any phase, the daemon up
and every other check), 1 when one failed, 2 when a program is missing, 77 (skipped) without
gRPC for Python or the stubs.
Under ctest (tests/load/CMakeLists.txt) HANDSCAND, HANDSCAN, MAKE_CREDENTIALS and PYTHONPATH
come from the environment.
"""
import argparse
import collections
import json
import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness  # noqa: E402  its PAUSE
from bad_calls import phase_bad_calls  # noqa: E402
from disconnects import phase_disconnects  # noqa: E402
from harness import ROOT, Checks, Rig, fmt, grpc_modules, log, page, printable  # noqa: E402
from stream_limit import phase_stream_limit  # noqa: E402
from viewers import phase_viewers, split_mix  # noqa: E402

SKIP = 77  # ctest's SKIP_RETURN_CODE: no gRPC for Python, or no stubs


def final_session(rig, checks):
    info = rig.bob.stop_session()
    manifest = {}
    try:
        with open(os.path.join(info.path, "manifest.json")) as f:
            manifest = json.load(f)
    except (OSError, ValueError) as e:
        log(f"manifest.json: {e}")
    fs = manifest.get("frame_sets", {})
    store = manifest.get("store", {})
    trig = manifest.get("trigger", {})
    r = {"name": info.name, "state": rig.hc.rig_pb2.SessionState.Name(info.state), "duration_s": info.duration_s,
         "triggers": info.triggers, "complete": info.complete, "partial": info.partial, "recorded": info.recorded,
         "store_dropped": info.store_dropped, "missed_deadlines": info.missed_deadlines,
         "incomplete": info.incomplete, "losses": list(info.losses),
         "manifest": {"complete": fs.get("complete"), "partial": fs.get("partial"),
                      "without_frames": fs.get("without_frames"), "sets_recorded": store.get("sets_recorded"),
                      "sets_dropped": store.get("sets_dropped"), "missed_deadlines": trig.get("missed_deadlines"),
                      "failed_pulses": trig.get("failed_pulses"), "pulses": trig.get("pulses"),
                      "incomplete": manifest.get("incomplete"), "losses": manifest.get("losses")}}
    lost = (info.partial + info.store_dropped + info.missed_deadlines + (fs.get("without_frames") or 0) +
            (trig.get("failed_pulses") or 0))
    r["sets_lost"] = lost
    checks.add("session.no_set_lost", lost == 0 and not info.incomplete and not manifest.get("incomplete", True)
               and info.recorded == info.complete == info.triggers,
               f"{info.triggers} triggers, {info.complete} complete, {info.recorded} recorded, {info.partial} "
               f"partial, {info.store_dropped} dropped, {info.missed_deadlines} deadlines missed, "
               f"losses {list(info.losses)}")
    return r


def daemon_log_summary(raw):
    """Counts by level; the error lines; the lines a terminal would not show as they are
    (control characters, bytes that are not UTF-8: what a client put in the log)."""
    lines = raw.splitlines()
    levels = collections.Counter()
    notable, unsafe = [], []
    for b in lines:
        line = b.decode("utf-8", "replace")
        for level in ("[error]", "[critical]", "[warning]"):
            if level in line:
                levels[level.strip("[]")] += 1
        if "[error]" in line or "[critical]" in line or "Sanitizer" in line:
            notable.append(line[:300])
        try:
            b.decode("utf-8")
            clean = printable(line.replace("\t", " "))
        except UnicodeDecodeError:
            clean = False
        if not clean:
            unsafe.append(repr(b[:300]))
    return {"lines": len(lines), "levels": dict(levels), "notable": notable[:20],
            "lines_with_control_characters_or_bad_utf8": len(unsafe), "unsafe_examples": unsafe[:5]}


def other_load():
    """What else this machine runs (another build shares the cores)."""
    out = subprocess.run(["ps", "-eo", "pcpu,comm", "--sort=-pcpu"], capture_output=True, text=True).stdout
    busy = [ln.strip() for ln in out.splitlines()[1:8] if ln.strip() and float(ln.split()[0]) >= 5.0]
    return {"loadavg": list(os.getloadavg()), "cpus": os.cpu_count(), "busy_processes": busy}


def print_summary(res, checks):
    p = print
    p(f"machine: {res['machine']['cpus']} cpus, load {', '.join(f'{x:.2f}' for x in res['machine']['loadavg'])} "
      f"at the start; busy then: {'; '.join(res['machine']['busy_processes']) or 'nothing'}")
    if "phase1" in res:
        r = res["phase1"]
        w0, w1 = r["without"], r["with"]
        p(f"phase 1  {r['viewers']} viewers {r['mix']} for {r['seconds']:.0f} s, against {r['seconds']:.0f} s "
          f"without")
        for name, w in (("without", w0), ("with", w1)):
            s = w["sets"]
            p(f"  {name:8s} sets lost {s['sets_lost']} (partial {s['partial']}, store dropped {s['store_dropped']}, "
              f"deadlines missed {s['missed_deadlines']}) of {s['triggers']} triggers; CPU {w['cpu_cores']:.3f} "
              f"cores; RSS {w['rss_mb_mean']:.0f} MB (max {w['rss_mb_max']:.0f}); threads max {w['threads_max']}; "
              f"fds max {w['fds_max']}; load {w['machine_load_1min'][1]:.2f}")
        p(f"  daemon CPU added {r['cpu_added_cores']:+.3f} cores, RSS added {r['rss_added_mb']:+.1f} MB; clients "
          f"used {w1.get('clients_cpu_cores', 0):.2f} cores; drops.subscriber +{w1['sets']['drops_subscriber']}")
        for kind, k in r["kinds"].items():
            extra = {"status": lambda: f", skipped max {k['skipped_max']}",
                     "results": lambda: f", dropped max {k['dropped_max']}",
                     "preview": lambda: f", latency {k['latency_ms_mean']:.1f} ms mean, {k['latency_ms_max']:.0f} max",
                     "web": lambda: f", thumbnails {k['thumbnails_per_s_per_viewer']:.1f}/s per viewer (page asks "
                                    f"{k['thumbnails_expected_per_s']:.0f})"}[kind]()
            p(f"  {kind:8s} {k['viewers']:3d} viewers: {k['updates_per_s_per_viewer']:.2f} updates/s per viewer "
              f"(asked {k['expected_per_s']:.0f}; slowest {k['updates_per_s_slowest_viewer']:.2f}), "
              f"{k['bytes_per_s_per_viewer'] / 1000:.1f} kB/s, {k['errors']} errors{extra}")
    if "phase2" in res:
        r = res["phase2"]
        p(f"phase 2  {r['disconnects']} abrupt disconnects in {r['seconds']:.1f} s: threads {r['baseline']['threads']}"
          f" -> peak {r['peak']['threads']} -> {r['after']['threads']}, fds {r['baseline']['fds']} -> peak "
          f"{r['peak']['fds']} -> {r['after']['fds']} ({'back' if r['after']['back'] else 'NOT back'} after "
          f"{r['after']['seconds']:.1f} s); sets lost {r['sets']['sets_lost']}; still served: GetStatus "
          f"{r['status_answers']}, WatchStatus {r['new_watch_status_served']}, WatchResults "
          f"{r['new_watch_results_served']}, /api/events {r['new_event_stream_served']}")
    if "phase3" in res:
        r = res["phase3"]
        lanes = ", ".join(f"{k} {v['per_s']:.0f}/s" for k, v in r["lanes"].items())
        p(f"phase 3  {r['calls']} bad calls in {r['issuing_seconds']:.1f} s: {r['achieved_per_s']:.0f}/s achieved "
          f"(asked {r['target_per_s']}; {lanes}); sets lost {r['sets']['sets_lost']}; daemon CPU "
          f"{r['daemon']['cpu_cores']:.2f} cores, clients {r['daemon'].get('clients_cpu_cores', 0):.2f}, RSS max "
          f"{r['daemon']['rss_mb_max']:.0f} MB, threads max {r['daemon']['threads_max']}, fds max "
          f"{r['daemon']['fds_max']}")
        p("  answers: " + ", ".join(f"{k} {v}" for k, v in sorted(r["codes"].items(), key=lambda kv: -kv[1])))
        p("  problems: " + (", ".join(f"{k} {v}" for k, v in r["problems"].items()) or "none"))
        for call, e in r["echo_check"].items():
            p(f"  echo    {call}: {e['code']}, message {e['length']} chars"
              f"{' with control characters' if e['control_characters'] else ''}")
        for name, v in r["probes"].items():
            p(f"  probe   {name}: {v['served']} served, {v['failed']} failed, p50 {v['ms_p50']:.1f} ms, max "
              f"{v['ms_max']:.0f} ms")
    if "phase4" in res:
        r = res["phase4"]
        p(f"phase 4  max_streams {r['max_streams']}: one viewer {r['one_viewer']['opened']} then "
          f"{r['one_viewer']['refusal']!r}")
        p(f"  second viewer +{r['second_viewer']['opened']} then {r['second_viewer']['refusal']!r}")
        p(f"  operators: {r['operators_streams_while_viewers_full']}, then +{r['operator']['opened']}, "
          f"{r['streams_open']} open, then {r['operator']['refusal']!r}; threads with all open "
          f"{r['threads_with_all_streams_open']}")
        p(f"  web: {r['web_events']['opened']} event streams, then {r['web_events']['refusal']!r}")
        for key in ("idle_connections_with_event_streams", "idle_connections_alone"):
            v = r[key]
            p(f"  web: {key.replace('_', ' ')}: page unanswered at {v['page_unanswered_at']} idle connections, "
              f"answered again by itself after {fmt(v.get('page_back_by_itself_after_s'))} s")
        sb = r["slow_bodies"]
        p(f"  web: {sb['connections']} slow POST bodies for {sb['seconds']} s: page answered {sb['answered']} of "
          f"{sb['probes']} probes")
        p("  daemon RSS (MB): " + ", ".join(f"{k.replace('_', ' ')} {v:.0f}" for k, v in r["rss_mb_by_step"].items()))
        p(f"  gRPC: {r['grpc_idle_connections']['opened']} idle connections: served "
          f"{r['grpc_idle_connections']['served']}; sets lost {r['sets']['sets_lost']}")
    if "session" in res:
        s = res["session"]
        p(f"session  {s['name']} {s['state']}: {s['triggers']} triggers, {s['complete']} complete, {s['recorded']} "
          f"recorded, sets lost {s['sets_lost']}, incomplete {s['incomplete']}; manifest {s['manifest']}")
    if "daemon" in res:
        lg = res["daemon"]["log"]
        p(f"daemon   up to the end {res['daemon']['up_to_the_end']}, exit status on SIGTERM "
          f"{res['daemon']['exit_status']}, log {lg['lines']} lines {lg['levels']}, "
          f"{lg['lines_with_control_characters_or_bad_utf8']} with control characters or bytes not UTF-8")
    failed = checks.failed()
    p(f"checks   {len(checks.items) - len(failed)} passed, {len(failed)} failed")
    for c in failed:
        p(f"  FAIL {c['check']}: {c['detail']}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", help="the build folder (default: $HANDSCAND's, or build)")
    ap.add_argument("--viewers", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=60, help="phase 1's windows, each")
    ap.add_argument("--disconnects", type=int, default=200)
    ap.add_argument("--bad-rate", type=int, default=1000, help="phase 3's calls per second")
    ap.add_argument("--bad-seconds", type=float, default=30)
    ap.add_argument("--max-streams", type=int, default=64, help="service.max_streams")
    ap.add_argument("--phases", default="1,2,3,4")
    ap.add_argument("--quick", action="store_true",
                    help="10 viewers for 5 s, 20 disconnects, 5 s of bad calls, the stream limit, "
                         "a third of the settling waits")
    ap.add_argument("--seed", type=int, default=24)
    ap.add_argument("--json", help="write every figure to this file")
    ap.add_argument("--daemon-log", help="copy handscand's stderr to this file")
    a = ap.parse_args()
    if a.quick:
        a.viewers, a.seconds, a.disconnects, a.bad_seconds = 10, 5, 20, 5
        harness.PAUSE = 1 / 3
    phases = {int(x) for x in a.phases.split(",") if x.strip()}
    if a.build:
        b = os.path.abspath(a.build)
        progs = {"handscand": f"{b}/daemon/handscand", "handscan": f"{b}/clients/handscan/handscan",
                 "stubs": f"{b}/python"}
    else:
        b = os.path.join(ROOT, "build")
        progs = {"handscand": os.environ.get("HANDSCAND") or f"{b}/daemon/handscand",
                 "handscan": os.environ.get("HANDSCAN") or f"{b}/clients/handscan/handscan",
                 "stubs": None if os.environ.get("HANDSCAND") else f"{b}/python"}
    progs["make_credentials"] = os.environ.get("MAKE_CREDENTIALS") or f"{ROOT}/deploy/make-credentials.sh"
    try:
        grpc_modules(progs["stubs"])
    except ImportError as e:
        print(f"skipped: {e}", file=sys.stderr)
        return SKIP
    for key in ("handscand", "handscan", "make_credentials"):
        if not os.access(progs[key], os.X_OK):
            print(f"{key}: {progs[key]} is not there (build it, or --build DIR)", file=sys.stderr)
            return 2
    page.HANDSCAND = progs["handscand"]
    page.MAKE_CREDENTIALS = progs["make_credentials"]

    checks = Checks()
    res = {"options": vars(a), "machine": other_load()}
    log(f"machine: {res['machine']}")
    tmp = tempfile.mkdtemp(prefix="handscan-misbehaving-")
    rig = None
    try:
        rig = Rig(a, progs, tmp)
        rig.start_session()
        res["baseline"] = {"threads": rig.proc.threads(), "fds": rig.proc.fds(), "rss_mb": rig.proc.rss_mb()}
        # Every sign-in before phase 3: its wrong tokens brake sign-ins from 127.0.0.1 for 10 minutes.
        cookies = {name: rig.sign_in(name) for name in ("alice", "carol", "bob", "eve")}
        web_viewers = split_mix(a.viewers)["web"] if 1 in phases else 0
        viewer_cookies = [rig.sign_in(("alice", "carol")[i % 2])[0] for i in range(web_viewers)]
        steps = ((1, "phase1", lambda: phase_viewers(rig, a, checks, viewer_cookies)),
                 (2, "phase2", lambda: phase_disconnects(rig, a, checks, cookies["alice"][0])),
                 (3, "phase3", lambda: phase_bad_calls(rig, a, checks, cookies)),
                 (4, "phase4", lambda: phase_stream_limit(rig, a, checks, cookies)))
        for number, key, run in steps:
            if number not in phases:
                continue
            if not rig.alive():
                checks.add(f"{key}.daemon_up_before", False, "handscand ended: " + rig.d.log()[-2000:])
                break
            res[key] = run()
        up = rig.alive()
        checks.add("daemon.up_to_the_end", up, "" if up else rig.d.log()[-2000:])
        if up:
            res["session"] = final_session(rig, checks)
    except Exception as e:  # noqa: BLE001  a crash of the harness is reported, and fails the run
        import traceback
        traceback.print_exc()
        checks.add("harness.ran", False, repr(e)[:400])
    finally:
        if rig is not None:
            up = rig.alive()
            rig.bob.close()
            rig.alice.close()
            rig.d.stop()
            code = rig.d.proc.returncode
            with open(rig.d.err.name, "rb") as f:
                text = f.read()
            if a.daemon_log:
                with open(a.daemon_log, "wb") as f:
                    f.write(text)
            res["daemon"] = {"up_to_the_end": up, "exit_status": code, "log": daemon_log_summary(text)}
            if up:
                checks.add("daemon.clean_exit_on_sigterm", code == 0, f"exit status {code}")
        shutil.rmtree(tmp, ignore_errors=True)
    res["checks"] = checks.items
    print_summary(res, checks)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=2, default=str)
    return 1 if checks.failed() else 0


if __name__ == "__main__":
    sys.exit(main())
