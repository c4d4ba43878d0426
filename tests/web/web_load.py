#!/usr/bin/python3
"""The web page under load (issue 23): N viewers for S seconds while 39 sim cameras record at
30 Hz, against the same session's S seconds without viewers just before.

Each viewer is what a browser on the page does: one event stream (/api/events) and every
camera's thumbnail every 0.5 s, over keep-alive connections. Prints, and with --json writes, the
frame sets lost (partial, dropped by the store, trigger deadlines missed), the daemon's CPU in
each half (from /proc), the viewers' bytes per second, the thumbnails' sizes, and the status
updates each viewer got.

  tests/web/web_load.py --build build [--viewers 20] [--seconds 60] [--json out.json]
"""
import argparse
import http.client
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import test_web_page as page  # noqa: E402


def cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Viewer(threading.Thread):
    def __init__(self, port, cookie, cameras, stop):
        super().__init__(daemon=True)
        self.port, self.cookie, self.cameras, self.stop = port, cookie, cameras, stop
        self.bytes = 0
        self.updates = 0
        self.thumbs = 0
        self.thumb_bytes = 0
        self.errors = 0

    def events(self):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
        c.request("GET", "/api/events", headers={"Cookie": self.cookie})
        r = c.getresponse()
        while not self.stop.is_set():
            line = r.fp.readline()
            if not line:
                break
            self.bytes += len(line)
            if line.startswith(b"data: "):
                self.updates += 1
        c.close()

    def run(self):
        t = threading.Thread(target=self.events, daemon=True)
        t.start()
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
        n = 0
        while not self.stop.is_set():
            start = time.monotonic()
            for i in range(self.cameras):
                n += 1
                try:
                    c.request("GET", f"/api/thumb/{i}?t={n}", headers={"Cookie": self.cookie})
                    r = c.getresponse()
                    data = r.read()
                    if r.status == 200:
                        self.thumbs += 1
                        self.thumb_bytes += len(data)
                    self.bytes += len(data)
                except (OSError, http.client.HTTPException):
                    self.errors += 1
                    c.close()
                    c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
            self.stop.wait(max(0.0, 0.5 - (time.monotonic() - start)))
        t.join(5)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--viewers", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=60)
    ap.add_argument("--json")
    a = ap.parse_args()
    b = os.path.abspath(a.build)
    page.HANDSCAND = f"{b}/daemon/handscand"
    page.HANDSCANCTL = f"{b}/clients/handscanctl/handscanctl"
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    page.MAKE_CREDENTIALS = f"{root}/deploy/make-credentials.sh"
    tmp = tempfile.mkdtemp(prefix="handscan-web-load-")
    try:
        tokens_file, tokens = page.make_credentials(os.path.join(tmp, "cred"))
        clip = os.path.join(tmp, "clip")
        subprocess.run([f"{b}/clients/handscan/handscan", "sim", "generate", "--preset", "ideal", "--out", clip, "--poses", "4",
                        "--width", "320", "--height", "240", "--detail", "1"], check=True,
                       capture_output=True)
        cams = "".join(f"  - {{name: cam_{i:02d}, width: 320, height: 240}}\n" for i in range(39))
        d = page.Daemon(tmp, cams, tokens_file, f"sim: {{clip: {clip}, poses: 4}}")
        try:
            bob = os.path.join(tmp, "cred", "tokens.d", "bob.token")
            d.ctl(bob, "session", "start", "--name", "load", "--rate", "30", "--raw", "--codec", "lz4")
            time.sleep(3)  # the session settles
            c0, t0 = cpu_seconds(d.proc.pid), time.monotonic()
            time.sleep(a.seconds)
            c1, t1 = cpu_seconds(d.proc.pid), time.monotonic()
            stop = threading.Event()
            viewers = []
            for _ in range(a.viewers):
                cookie, _ = d.sign_in(tokens["alice"])
                v = Viewer(d.port, cookie, 39, stop)
                v.start()
                viewers.append(v)
            c2, t2 = cpu_seconds(d.proc.pid), time.monotonic()
            time.sleep(a.seconds)
            c3, t3 = cpu_seconds(d.proc.pid), time.monotonic()
            stop.set()
            for v in viewers:
                v.join(10)
            status = json.loads(d.ctl(bob, "--json", "status"))
            d.ctl(bob, "session", "stop")
            s = status["session"]
        finally:
            d.stop()
        watched = t3 - t2
        r = {
            "viewers": a.viewers,
            "seconds": a.seconds,
            "triggers": int(s["triggers"]),
            "complete": int(s["complete"]),
            "partial": int(s["partial"]),
            "store_dropped": int(s["store_dropped"]),
            "missed_deadlines": int(s["missed_deadlines"]),
            "drops_subscriber": int(status["drops"]["subscriber"]),
            "daemon_cpu_without_viewers": (c1 - c0) / (t1 - t0),
            "daemon_cpu_with_viewers": (c3 - c2) / watched,
            "bytes_per_second_per_viewer": sum(v.bytes for v in viewers) / len(viewers) / watched,
            "thumbnail_bytes_mean": sum(v.thumb_bytes for v in viewers) / max(1, sum(v.thumbs for v in viewers)),
            "thumbnails_per_second_per_viewer": sum(v.thumbs for v in viewers) / len(viewers) / watched,
            "status_updates_per_second_per_viewer": sum(v.updates for v in viewers) / len(viewers) / watched,
            "viewer_errors": sum(v.errors for v in viewers),
        }
        r["daemon_cpu_added"] = r["daemon_cpu_with_viewers"] - r["daemon_cpu_without_viewers"]
        r["sets_lost"] = r["partial"] + r["store_dropped"] + r["missed_deadlines"]
        for k, v in r.items():
            print(f"{k:40s} {v:.3f}" if isinstance(v, float) else f"{k:40s} {v}")
        if a.json:
            with open(a.json, "w") as f:
                json.dump(r, f, indent=2)
        return 0 if r["sets_lost"] == 0 and r["viewer_errors"] == 0 else 1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
