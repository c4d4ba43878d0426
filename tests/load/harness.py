"""The rig the load tests run against, and what they measure of it.

handscand (tests/web/test_web_page.py's Daemon, with service.max_streams) on 39 sim cameras of a
rendered clip, tokens for two viewers and two operators; its CPU, RSS, threads and fds from /proc;
the session's counters from Status; the checks a run passes or fails.
"""
import os
import statistics
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "tests", "web"))
import test_web_page as page  # noqa: E402  handscand with its page, credentials, sign-in
import web_load  # noqa: E402  cpu_seconds; its Viewer is the page's viewer

from wire import events_request, http_request, http_status_of, tcp_connect  # noqa: E402


RATE_HZ = 30
CAMERAS = 39
WEB_MAX_VIEWERS = 48  # daemon/web/web_page.h WebOptions::max_viewers (not configurable)
WEB_THREADS = WEB_MAX_VIEWERS + 16  # its HTTP server's threads (web_page.cpp)
MARGIN = 5  # threads and fds the daemon may keep above its baseline after a phase
CLEAR_MESSAGE_CHARS = 300  # an error message longer than this does not echo "at most 64 bytes"


def log(msg):
    sys.stderr.write(time.strftime("%H:%M:%S ") + msg + "\n")
    sys.stderr.flush()


def grpc_modules(stubs):
    """grpc and handscan.client (stubs: the folder of the generated handscan/v1, or None for
    PYTHONPATH's). Every channel gets its own connection, as separate programs would."""
    for p in (stubs, os.path.join(ROOT, "clients", "python")):
        if p and p not in sys.path:
            sys.path.insert(0, p)
    import grpc
    from handscan import client
    if not getattr(grpc, "_handscan_own_connections", False):
        shared = grpc.insecure_channel

        def own(target, options=None, compression=None):
            return shared(target, list(options or []) + [("grpc.use_local_subchannel_pool", 1)],
                          compression)
        grpc.insecure_channel = own
        grpc._handscan_own_connections = True
    return grpc, client


def printable(text):
    return all(32 <= ord(ch) != 127 for ch in text)


def clear_message(text):
    return bool(text) and len(text) <= CLEAR_MESSAGE_CHARS and printable(text)


class DaemonProcess:
    """handscand's figures from /proc: CPU seconds (utime + stime), RSS (VmRSS, MB), threads and
    open fds."""

    def __init__(self, pid):
        self.pid = pid

    def cpu_seconds(self):
        return web_load.cpu_seconds(self.pid)

    def _status(self, key):
        with open(f"/proc/{self.pid}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
        return 0

    def rss_mb(self):
        return self._status("VmRSS") / 1024

    def threads(self):
        return self._status("Threads")

    def fds(self):
        return len(os.listdir(f"/proc/{self.pid}/fd"))

    def sample(self):
        return {"rss_mb": self.rss_mb(), "threads": self.threads(), "fds": self.fds()}


def process_cpu(pids):
    """The CPU seconds of the client processes `pids` (those gone count 0)."""
    total = 0.0
    for pid in pids:
        try:
            total += web_load.cpu_seconds(pid)
        except OSError:
            pass
    return total


class Sampler(threading.Thread):
    """The daemon's RSS, threads and fds every `period` s until stop()."""

    def __init__(self, proc, period=0.5):
        super().__init__(daemon=True)
        self.proc, self.period = proc, period
        self.samples = []
        self.halt = threading.Event()
        self.died = False

    def run(self):
        while True:
            try:
                self.samples.append(self.proc.sample())
            except OSError:
                self.died = True
                return
            if self.halt.wait(self.period):
                return

    def stop(self):
        self.halt.set()
        self.join(5)
        try:
            self.samples.append(self.proc.sample())
        except OSError:
            self.died = True
        return self.summary()

    def summary(self):
        s = self.samples or [{"rss_mb": 0, "threads": 0, "fds": 0}]
        return {"rss_mb_mean": statistics.fmean(x["rss_mb"] for x in s),
                "rss_mb_max": max(x["rss_mb"] for x in s),
                "threads_max": max(x["threads"] for x in s),
                "threads_end": s[-1]["threads"],
                "fds_max": max(x["fds"] for x in s),
                "fds_end": s[-1]["fds"]}


class Daemon(page.Daemon):
    """page.Daemon's handscand (its page on a free loopback port, tokens), with
    service.max_streams."""

    def __init__(self, folder, cameras_yaml, tokens_file, sim_yaml, max_streams):
        self.folder = folder
        self.port = page.free_port()
        self.socket = os.path.join(folder, "d.sock")
        config = os.path.join(folder, "d.yaml")
        with open(config, "w") as f:
            f.write(f"storage: {{root: {folder}/data}}\n{sim_yaml}\n"
                    f"service: {{listen: 'unix:{self.socket}', tokens: {tokens_file}, "
                    f"web: '127.0.0.1:{self.port}', max_streams: {max_streams}}}\n"
                    f"cameras:\n{cameras_yaml}")
        self.err = open(os.path.join(folder, "d.err"), "w+")
        self.proc = subprocess.Popen([page.HANDSCAND, "--config", config], stdout=subprocess.DEVNULL,
                                     stderr=self.err)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError("handscand ended: " + self.log())
            if "web page on" in self.log():
                return
            time.sleep(0.05)
        raise RuntimeError("handscand did not serve its page: " + self.log())


class Rig:
    """handscand on 39 sim cameras recording at 30 Hz, its tokens, its web sign-ins."""

    def __init__(self, a, progs, tmp):
        self.a, self.progs, self.tmp = a, progs, tmp
        self.grpc, self.hc = grpc_modules(progs["stubs"])
        cred = os.path.join(tmp, "cred")
        subprocess.run([progs["make_credentials"], "--out", cred, "--token", "alice:viewer",
                        "--token", "carol:viewer", "--token", "bob:operator", "--token", "eve:operator"],
                       check=True, capture_output=True)
        self.tokens = {}
        for name in ("alice", "carol", "bob", "eve"):
            with open(os.path.join(cred, "tokens.d", name + ".token")) as f:
                self.tokens[name] = f.read().split()[0]
        log("rendering the clip (39 cameras, 320x240, 4 poses)")
        clip = os.path.join(tmp, "clip")
        subprocess.run([progs["handscan"], "sim", "generate", "--preset", "ideal", "--out", clip, "--poses", "4", "--width", "320",
                        "--height", "240", "--detail", "1"], check=True, capture_output=True, timeout=600)
        cams = "".join(f"  - {{name: cam_{i:02d}, width: 320, height: 240}}\n" for i in range(CAMERAS))
        self.max_streams = a.max_streams
        self.d = Daemon(tmp, cams, os.path.join(cred, "tokens"), f"sim: {{clip: {clip}, poses: 4}}",
                        a.max_streams)
        self.target = "unix:" + self.d.socket
        self.port = self.d.port
        self.proc = DaemonProcess(self.d.proc.pid)
        self.bob = self.hc.Client(self.target, token=self.tokens["bob"], timeout=10)
        self.alice = self.hc.Client(self.target, token=self.tokens["alice"], timeout=10)
        self.started_threads = self.proc.threads()
        self.started_fds = self.proc.fds()

    def start_session(self):
        info = self.bob.start_session("misbehaving", rate_hz=RATE_HZ, record_frames=True, codec="lz4")
        log(f"session {info.name} recording at {RATE_HZ} Hz ({info.path})")
        pause(3)  # the session settles

    def sign_in(self, who):
        """(cookie, csrf). Before phase 3: its wrong tokens brake every later sign-in by 2 s."""
        got = self.d.sign_in(self.tokens[who])
        if not got:
            raise RuntimeError(f"sign-in of {who} refused")
        return got

    def alive(self):
        return self.d.proc.poll() is None

    def counters(self):
        s = self.bob.status()
        ss = s.session
        return {"triggers": ss.triggers, "complete": ss.complete, "partial": ss.partial,
                "recorded": ss.recorded, "store_dropped": ss.store_dropped,
                "missed_deadlines": ss.missed_deadlines, "drops_camera": s.drops.camera,
                "drops_subscriber": s.drops.subscriber, "subscribers": s.subscribers,
                "running": s.session_running}


def sets_lost(c0, c1):
    d = {k: c1[k] - c0[k] for k in ("triggers", "complete", "partial", "store_dropped", "missed_deadlines",
                                    "drops_camera", "drops_subscriber")}
    d["sets_lost"] = d["partial"] + d["store_dropped"] + d["missed_deadlines"]
    d["session_running"] = c1["running"]
    return d


class Window:
    """The daemon's CPU, RSS, threads, fds and the session's losses over a `with` block."""

    def __init__(self, rig, extra_pids=()):
        self.rig, self.extra_pids = rig, list(extra_pids)

    def __enter__(self):
        self.c0 = self.rig.counters()
        self.sampler = Sampler(self.rig.proc)
        self.cpu0, self.others0 = self.rig.proc.cpu_seconds(), process_cpu(self.extra_pids)
        self.t0 = time.monotonic()
        self.load0 = os.getloadavg()[0]
        self.sampler.start()
        return self

    def __exit__(self, *exc):
        if exc[0] is not None:
            return False
        t1 = time.monotonic()
        cpu1, others1 = self.rig.proc.cpu_seconds(), process_cpu(self.extra_pids)
        self.summary = self.sampler.stop()
        self.c1 = self.rig.counters()
        dt = t1 - self.t0
        self.result = {"seconds": dt, "cpu_cores": (cpu1 - self.cpu0) / dt, **self.summary,
                       "machine_load_1min": [self.load0, os.getloadavg()[0]],
                       "sets": sets_lost(self.c0, self.c1)}
        if self.extra_pids:
            self.result["clients_cpu_cores"] = (others1 - self.others0) / dt
        return False


class Checks:
    def __init__(self):
        self.items = []

    def add(self, name, ok, detail=""):
        self.items.append({"check": name, "ok": bool(ok), "detail": detail})
        log(("ok    " if ok else "FAIL  ") + name + (f": {detail}" if detail else ""))
        return ok

    def failed(self):
        return [c for c in self.items if not c["ok"]]


# The waits that let the daemon settle (3 s after the session starts, before a baseline, with
# streams left unread), scaled down by --quick: every check still waits for what it checks.
PAUSE = 1.0


def pause(seconds):
    time.sleep(seconds * PAUSE)


def settle(proc, threads, fds, timeout=15.0):
    """Waits until the daemon has at most MARGIN threads and fds over (threads, fds)."""
    t0 = time.monotonic()
    while True:
        th, fd = proc.threads(), proc.fds()
        if th <= threads + MARGIN and fd <= fds + MARGIN:
            return {"back": True, "seconds": time.monotonic() - t0, "threads": th, "fds": fd}
        if time.monotonic() - t0 > timeout:
            return {"back": False, "seconds": timeout, "threads": th, "fds": fd}
        time.sleep(0.25)


def quiet_baseline(proc, seconds=3.0):
    """Threads and fds once they stop falling (the least over `seconds`, scaled by PAUSE)."""
    th, fd = proc.threads(), proc.fds()
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds * PAUSE:
        time.sleep(0.25)
        th, fd = min(th, proc.threads()), min(fd, proc.fds())
    return th, fd


def first_message_within(rig, seconds=5.0, results=False):
    c = rig.hc.Client(rig.target, token=rig.tokens["alice"], timeout=seconds)
    try:
        s = c.watch_results(seconds=seconds) if results else c.watch_status(rate_hz=10, seconds=seconds)
        for _ in s:
            s.cancel()
            return True
        return False
    except rig.hc.RpcError as e:
        log(f"a new stream refused: {e}")
        return False
    finally:
        c.close()


def first_event_within(rig, cookie, seconds=5.0):
    s = tcp_connect(rig.port, seconds)
    try:
        s.sendall(events_request(cookie))
        data, t0 = b"", time.monotonic()
        s.settimeout(seconds)
        while b"\ndata: " not in data and time.monotonic() - t0 < seconds:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
        return http_status_of(data) == 200 and b"\ndata: " in data
    except OSError:
        return False
    finally:
        s.close()


def served(rig, cookie):
    """Whether a viewer's GetStatus and GetPreview, an operator's GetRig and the page's
    /api/status are answered now (within 5 s each)."""
    got = {}
    alice = rig.hc.Client(rig.target, token=rig.tokens["alice"], timeout=5)
    bob = rig.hc.Client(rig.target, token=rig.tokens["bob"], timeout=5)
    for name, call in (("GetStatus", alice.status), ("GetPreview", lambda: alice.preview(1, decode=False)),
                       ("GetRig", bob.rig)):
        try:
            call()
            got[name] = True
        except rig.hc.RpcError as e:
            got[name] = str(e)[:120]
    status, _, _ = http_request(rig.port, "GET", "/api/status", headers={"Cookie": cookie}, timeout=5)
    got["web /api/status"] = True if status == 200 else str(status)
    alice.close()
    bob.close()
    return got


def close_all(things):
    for t in things:
        try:
            (t.cancel if hasattr(t, "cancel") else t.close)()
        except Exception:  # noqa: BLE001
            pass


def fmt(v):
    return f"{v:.3f}" if isinstance(v, float) else str(v)
