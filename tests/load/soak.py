#!/usr/bin/python3
"""The soak (issue 24): handscand recording the 39-camera sim rig at 30 Hz for a set time, with
two web page viewers (event stream and every thumbnail each 0.5 s) and a results watcher
(WatchResults), sampling every 10 s what the session lost (partial sets, sets the store dropped,
trigger deadlines missed, and Status's drops by cause), the daemon's resident memory, open file
descriptors and threads. Writes the samples as CSV, a plot (PNG, with python3-matplotlib) and a
JSON summary; exits 0 only when nothing was lost, RSS grew less than 5 % from the first sample
after the warm-up to the last, and the fds and threads ended where they were after it (±2).

With rt-tests' cyclictest installed, a probe runs beside the daemon: one SCHED_FIFO thread per
CPU at priority 79 (just under the trigger thread's 80) waking every 1 ms, recording every wake-up
more than 5 ms late. Each trigger deadline the daemon skipped (its log says when, and how long the
thread was held) is set beside what the probe saw then: a hold both saw is the machine's (a VM's
vCPU not running), one only the daemon saw is the daemon's own.

Not in the default CI (it takes --minutes). `make soak` runs 30 minutes.

  tests/load/soak.py --build build --minutes 30 --out /tmp/handscan-soak
"""
import argparse
import csv
import json
import os
import re
import signal
import shutil
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tests", "web"))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
import test_web_page as page  # noqa: E402
import web_load  # noqa: E402

SAMPLE_S = 10
WARMUP_S = 60
FIELDS = ["t_s", "triggers", "complete", "partial", "store_dropped", "missed_deadlines",
          "drops_camera", "drops_assembler", "drops_stage", "drops_store", "drops_subscriber",
          "backlog_peak_mb", "rss_mb", "fds", "threads", "cpu_cores", "results_received", "viewer_updates"]


def proc_status(pid):
    """(RSS in MB, threads) from /proc/PID/status."""
    rss, threads = 0.0, 0
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1]) / 1024
            elif line.startswith("Threads:"):
                threads = int(line.split()[1])
    return rss, threads


def open_fds(pid):
    return len(os.listdir(f"/proc/{pid}/fd"))


class ResultsWatcher(threading.Thread):
    """A WatchResults stream read to the end, reconnecting if the daemon ends it."""

    def __init__(self, target, token, stop):
        super().__init__(daemon=True)
        self.target, self.token, self.stop = target, token, stop
        self.received = 0
        self.errors = 0

    def run(self):
        from handscan.client import Client
        with Client(self.target, token=self.token) as c:
            while not self.stop.is_set():
                try:
                    stream = c.watch_results(components=["markers"], seconds=30)
                    for _ in stream:
                        self.received += 1
                        if self.stop.is_set():
                            stream.cancel()
                            break
                except Exception:  # noqa: BLE001 — counted; the soak says so
                    self.errors += 1
                    self.stop.wait(1)


PROBE_SPIKE_US = 5000
SKIP_LINE = re.compile(r"(\d+) trigger deadline\(s\) skipped at ([0-9.]+) s \(CLOCK_MONOTONIC\): "
                       r"the trigger thread was held ([0-9.]+) ms")
SPIKE_LINE = re.compile(r"T:\s*(\d+) Spike:\s*(\d+): TS:\s*(\d+)")


class Probe:
    """cyclictest beside the daemon (nothing runs when rt-tests is not installed)."""

    def __init__(self):
        self.proc = None
        if shutil.which("cyclictest"):
            self.proc = subprocess.Popen(
                ["cyclictest", "-q", "-m", "-p", "79", "-t", "2", "-a", "-i", "1000",
                 f"--spike={PROBE_SPIKE_US}", "--spike-nodes=100000"],
                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)

    def finish(self):
        """{max_us, spikes: [(cpu, late_us, at_s CLOCK_MONOTONIC)]}, or None."""
        if not self.proc:
            return None
        self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=30)
        self.proc = None
        spikes = [(int(c), int(us), int(ts) / 1e6) for c, us, ts in SPIKE_LINE.findall(out)]
        maxes = [int(m) for m in re.findall(r"Max:\s*(\d+)", out)]
        return {"max_us": max(maxes, default=0), "spikes": spikes}

    def kill(self):
        """Ends the probe if finish() did not (the soak failed on the way)."""
        if self.proc:
            self.proc.kill()
            self.proc.wait()


def skips_beside_probe(daemon_log, probe):
    """Each skip the daemon logged, with the probe's longest lateness around it (ms)."""
    out = []
    for n, at, held in SKIP_LINE.findall(daemon_log):
        at, held = float(at), float(held) / 1e3
        row = {"at_s": at, "deadlines": int(n), "held_ms": round(held * 1e3, 1)}
        if probe is not None:
            # The probe's thread wakes late by as long as the hold it shared, at about its end.
            near = [us for _, us, ts in probe["spikes"] if at - held - 0.1 <= ts <= at + 0.1]
            row["probe_late_ms"] = round(max(near, default=0) / 1e3, 1)
        out.append(row)
    return out


def plot(rows, png):
    try:
        import matplotlib
    except ImportError:
        return "python3-matplotlib missing: no plot"
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = [r["t_s"] / 60 for r in rows]
    fig, ax = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    lost = [r["partial"] + r["store_dropped"] + r["missed_deadlines"] for r in rows]
    ax[0].plot(t, lost, label="sets lost")
    ax[0].plot(t, [r["drops_camera"] + r["drops_subscriber"] for r in rows], label="frames / updates dropped")
    ax[0].set_ylabel("count")
    ax[0].legend()
    ax[1].plot(t, [r["rss_mb"] for r in rows])
    ax[1].set_ylabel("RSS (MB)")
    ax[2].plot(t, [r["fds"] for r in rows], label="open fds")
    ax[2].plot(t, [r["threads"] for r in rows], label="threads")
    ax[2].legend()
    ax[3].plot(t, [r["cpu_cores"] for r in rows])
    ax[3].set_ylabel("CPU (cores)")
    ax[3].set_xlabel("minutes")
    fig.suptitle("handscand soak: 39 sim cameras at 30 Hz, recording, 2 viewers, 1 results watcher")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    return png


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--minutes", type=float, default=30)
    ap.add_argument("--out", default="/tmp/handscan-soak", help="folder for soak.csv, soak.png, soak.json")
    ap.add_argument("--keep", action="store_true", help="keep the recorded session")
    a = ap.parse_args()
    b = os.path.abspath(a.build)
    sys.path.insert(0, os.path.join(b, "python"))  # the generated gRPC stubs (handscan.v1)
    page.HANDSCAND = f"{b}/daemon/handscand"
    page.HANDSCANCTL = f"{b}/clients/handscanctl/handscanctl"
    page.MAKE_CREDENTIALS = f"{ROOT}/deploy/make-credentials.sh"
    os.makedirs(a.out, exist_ok=True)
    tmp = tempfile.mkdtemp(prefix="handscan-soak-")
    rows = []
    try:
        tokens_file, tokens = page.make_credentials(os.path.join(tmp, "cred"))
        clip = os.path.join(tmp, "clip")
        # 160×120: 30 minutes of 39 cameras at 30 Hz is about 40 GB raw, less in lz4.
        subprocess.run([f"{b}/clients/handscan/handscan", "sim", "generate", "--preset", "ideal", "--out", clip, "--poses", "4",
                        "--width", "160", "--height", "120", "--detail", "1"], check=True,
                       capture_output=True)
        cams = "".join(f"  - {{name: cam_{i:02d}, width: 160, height: 120}}\n" for i in range(39))
        d = page.Daemon(tmp, cams, tokens_file, f"sim: {{clip: {clip}, poses: 4}}")
        stop = threading.Event()
        probe = None
        try:
            pid = d.proc.pid
            bob = os.path.join(tmp, "cred", "tokens.d", "bob.token")
            d.ctl(bob, "session", "start", "--name", "soak", "--rate", "30", "--raw", "--codec", "lz4")
            viewers = []
            for _ in range(2):
                cookie, _ = d.sign_in(tokens["alice"])
                v = web_load.Viewer(d.port, cookie, 39, stop)
                v.start()
                viewers.append(v)
            watcher = ResultsWatcher("unix:" + d.socket, tokens["alice"], stop)
            watcher.start()
            probe = Probe()
            start = time.monotonic()
            cpu0, t_prev = web_load.cpu_seconds(pid), start
            end = start + a.minutes * 60
            while True:
                now = time.monotonic()
                st = json.loads(d.ctl(bob, "--json", "status"))
                s, dr = st["session"], st["drops"]
                rss, threads = proc_status(pid)
                cpu = web_load.cpu_seconds(pid)
                row = {
                    "t_s": round(now - start, 1),
                    "triggers": int(s.get("triggers", 0)), "complete": int(s.get("complete", 0)),
                    "partial": int(s.get("partial", 0)), "store_dropped": int(s.get("store_dropped", 0)),
                    "missed_deadlines": int(s.get("missed_deadlines", 0)),
                    "drops_camera": int(dr.get("camera", 0)), "drops_assembler": int(dr.get("assembler", 0)),
                    "drops_stage": int(dr.get("stage", 0)), "drops_store": int(dr.get("store", 0)),
                    "drops_subscriber": int(dr.get("subscriber", 0)),
                    "backlog_peak_mb": round(float(st.get("store", {}).get("backlog_peak_mb", 0)), 1),
                    "rss_mb": round(rss, 1), "fds": open_fds(pid), "threads": threads,
                    "cpu_cores": round((cpu - cpu0) / (now - t_prev), 3) if now - t_prev > 1 else 0.0,
                    "results_received": watcher.received,
                    "viewer_updates": sum(v.updates for v in viewers),
                }
                cpu0, t_prev = cpu, now
                rows.append(row)
                print(" ".join(f"{k}={row[k]}" for k in FIELDS), flush=True)
                if now >= end:
                    break
                time.sleep(max(0.0, min(SAMPLE_S, end - time.monotonic())))
            stop.set()
            probe_result = probe.finish()
            for v in viewers:
                v.join(10)
            watcher.join(10)
            # Exit status 1 says the session is incomplete: the manifest tells what was lost.
            stop_out = subprocess.run([page.HANDSCANCTL, "--target", "unix:" + d.socket, "--token-file", bob,
                                       "session", "stop"], capture_output=True, text=True, timeout=120)
            if stop_out.returncode not in (0, 1):
                raise RuntimeError("handscanctl session stop: " + stop_out.stderr)
            session = os.path.join(tmp, "data", "sessions", "soak")
            with open(os.path.join(session, "manifest.json")) as f:
                manifest = json.load(f)
            skips = skips_beside_probe(d.log(), probe_result)
        finally:
            stop.set()
            if probe is not None:
                probe.kill()
            d.stop()
        with open(os.path.join(a.out, "soak.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, FIELDS)
            w.writeheader()
            w.writerows(rows)
        png = plot(rows, os.path.join(a.out, "soak.png"))
        warm = next((r for r in rows if r["t_s"] >= WARMUP_S), rows[0])
        last = rows[-1]
        after = [r for r in rows if r["t_s"] >= warm["t_s"]]
        lost = last["partial"] + last["store_dropped"] + last["missed_deadlines"]
        dropped = sum(last[k] for k in ("drops_camera", "drops_assembler", "drops_stage", "drops_store",
                                        "drops_subscriber"))
        r = {
            "minutes": a.minutes,
            "triggers": last["triggers"],
            "complete": last["complete"],
            "sets_lost": lost,
            "drops": dropped,
            "manifest_state": manifest.get("state"),
            "manifest_incomplete": manifest.get("incomplete"),
            "rss_mb_after_warmup": warm["rss_mb"],
            "rss_mb_end": last["rss_mb"],
            "rss_growth": (last["rss_mb"] - warm["rss_mb"]) / warm["rss_mb"],
            # Memory a backlog took stays resident (the daemon's memory is locked): a step in RSS
            # with one in the store's backlog peak is that, not a leak.
            "store_backlog_peak_mb": last["backlog_peak_mb"],
            "fds_after_warmup": warm["fds"], "fds_end": last["fds"],
            "fds_range": [min(x["fds"] for x in after), max(x["fds"] for x in after)],
            "threads_after_warmup": warm["threads"], "threads_end": last["threads"],
            "threads_range": [min(x["threads"] for x in after), max(x["threads"] for x in after)],
            "daemon_cpu_cores_mean": sum(x["cpu_cores"] for x in rows[1:]) / max(1, len(rows) - 1),
            "results_received": last["results_received"],
            "results_watcher_errors": watcher.errors,
            "viewer_errors": sum(v.errors for v in viewers),
            "plot": png,
            "trigger_longest_hold_ms": manifest.get("trigger", {}).get("longest_hold_ms"),
            "trigger_standby_pulses": manifest.get("trigger", {}).get("standby_pulses"),
            "trigger_lateness_us": manifest.get("trigger", {}).get("lateness_us"),
            "skips": skips,
        }
        if probe_result is not None:
            sp = probe_result["spikes"]
            r["probe_max_late_ms"] = probe_result["max_us"] / 1e3
            r["probe_wakeups_late_over_5ms"] = len(sp)
            r["probe_wakeups_late_over_16ms"] = sum(1 for _, us, _ in sp if us > 16000)
        r["ok"] = (lost == 0 and dropped == 0 and r["manifest_incomplete"] is False and
                   r["rss_growth"] < 0.05 and abs(r["fds_end"] - r["fds_after_warmup"]) <= 2 and
                   abs(r["threads_end"] - r["threads_after_warmup"]) <= 2)
        with open(os.path.join(a.out, "soak.json"), "w") as f:
            json.dump(r, f, indent=2)
        for k, v in r.items():
            print(f"{k:28s} {v:.4f}" if isinstance(v, float) else f"{k:28s} {v}")
        return 0 if r["ok"] else 1
    finally:
        if a.keep:
            print(f"kept: {tmp}", file=sys.stderr)
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
