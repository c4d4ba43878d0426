"""Phase 1: N viewers for S s while the session records, against the same session's S s without
viewers just before. The viewers are WatchStatus at 10 Hz, WatchResults, a camera's preview every
0.5 s, and the web page's (tests/web/web_load.py's Viewer: an event stream and every thumbnail
each 0.5 s), in MIX's proportions, spread over processes (Python's GIL); each counts what it got."""
import collections
import multiprocessing
import statistics
import threading
import time

from harness import CAMERAS, RATE_HZ, Window, grpc_modules, log, pause, web_load


MIX = (("status", 15), ("results", 10), ("preview", 10), ("web", 15))  # of 50 viewers
EXPECTED_PER_S = {"status": 10.0, "results": float(RATE_HZ), "preview": 2.0, "web": 5.0}
VIEWERS_PER_PROCESS = 8  # Python's GIL: the viewers are spread over processes


def split_mix(n):
    """n viewers in MIX's proportions (largest remainders)."""
    total = sum(k for _, k in MIX)
    exact = [(kind, n * k / total) for kind, k in MIX]
    counts = {kind: int(x) for kind, x in exact}
    rest = sorted(exact, key=lambda kx: kx[1] - int(kx[1]), reverse=True)
    for kind, _ in rest[:n - sum(counts.values())]:
        counts[kind] += 1
    return counts


class Tally:
    """One viewer's counts, written by its own thread only."""
    __slots__ = ("updates", "bytes", "errors", "extra", "latency_sum", "latency_max", "first_error")

    def __init__(self):
        self.updates = self.bytes = self.errors = self.extra = 0
        self.latency_sum = self.latency_max = 0.0
        self.first_error = ""


FIELDS = 6  # per viewer in the shared array: updates, bytes, errors, extra, latency_sum, latency_max


def viewer_process(kind, stubs, target, web_port, creds, shared, stop, ready, out):
    """A process of `len(creds)` viewers of one kind until `stop`; counts go to `shared`."""
    grpc, hc = grpc_modules(stubs)
    tallies = [Tally() for _ in creds]
    halt = threading.Event()
    streams, clients, web_viewers = [], [], []
    lock = threading.Lock()

    def stream_viewer(t, token, open_stream, note):
        c = hc.Client(target, token=token, timeout=10)
        with lock:
            clients.append(c)
        while not halt.is_set():
            try:
                s = open_stream(c)
                with lock:
                    streams.append(s)
                for m in s:
                    t.updates += 1
                    t.bytes += m.ByteSize()
                    note(t, m)
            except hc.RpcError as e:
                if halt.is_set():
                    break
                t.errors += 1
                t.first_error = t.first_error or str(e)[:300]
                halt.wait(0.5)

    def preview_viewer(t, token, camera):
        c = hc.Client(target, token=token, timeout=10)
        with lock:
            clients.append(c)
        due = time.monotonic()
        while not halt.is_set():
            t0 = time.monotonic()
            try:
                jpeg = c.preview(camera, decode=False)
                lat = time.monotonic() - t0
                t.updates += 1
                t.bytes += len(jpeg)
                t.latency_sum += lat
                t.latency_max = max(t.latency_max, lat)
            except hc.RpcError as e:
                t.errors += 1
                t.first_error = t.first_error or str(e)[:300]
            due += 0.5
            halt.wait(max(0.0, due - time.monotonic()))

    def skipped(t, m):
        t.extra = m.skipped

    def dropped(t, m):
        t.extra = max(t.extra, m.dropped)

    threads = []
    for t, cred in zip(tallies, creds):
        if kind == "status":
            th = threading.Thread(target=stream_viewer, daemon=True,
                                  args=(t, cred, lambda c: c.watch_status(rate_hz=10), skipped))
        elif kind == "results":
            th = threading.Thread(target=stream_viewer, daemon=True,
                                  args=(t, cred, lambda c: c.watch_results(), dropped))
        elif kind == "preview":
            th = threading.Thread(target=preview_viewer, daemon=True, args=(t, cred[0], cred[1]))
        else:
            th = web_load.Viewer(web_port, cred, CAMERAS, halt)
            web_viewers.append((t, th))
        threads.append(th)
        th.start()

    def publish():
        for t, v in web_viewers:
            t.updates, t.bytes, t.errors, t.extra = v.updates, v.bytes, v.errors, v.thumbs
        for i, t in enumerate(tallies):
            shared[i * FIELDS:(i + 1) * FIELDS] = [t.updates, t.bytes, t.errors, t.extra, t.latency_sum,
                                                 t.latency_max]

    with ready.get_lock():
        ready.value += 1
    while not stop.wait(0.1):
        publish()
    publish()
    halt.set()
    with lock:
        for s in streams:
            s.cancel()
    for th in threads:
        th.join(10)
    with lock:
        for c in clients:
            c.close()
    publish()
    out.put({"kind": kind, "errors": [t.first_error for t in tallies if t.first_error][:5]})


def phase_viewers(rig, a, checks, cookies):
    counts = split_mix(a.viewers)
    grpc_streams = counts["status"] + counts["results"]
    viewer_cap = max(1, a.max_streams - a.max_streams // 4)
    if grpc_streams > viewer_cap:
        log(f"warning: {grpc_streams} gRPC viewer streams, more than the {viewer_cap} viewers may hold "
            f"(service.max_streams {a.max_streams}): raise --max-streams")
    log(f"phase 1: {a.seconds:.0f} s without viewers")
    with Window(rig) as without:
        time.sleep(a.seconds)
    log(f"phase 1: starting {a.viewers} viewers {counts}")
    ctx = multiprocessing.get_context("spawn")
    stop, ready, out = ctx.Event(), ctx.Value("i", 0), ctx.Queue()
    viewer_tokens = [rig.tokens["alice"], rig.tokens["carol"]]
    groups = []  # (kind, process, shared array, viewers)
    web_cookies = iter(cookies)
    for kind, n in counts.items():
        creds = []
        for i in range(n):
            if kind == "web":
                creds.append(next(web_cookies))
            elif kind == "preview":
                creds.append((viewer_tokens[i % 2], i % CAMERAS))
            else:
                creds.append(viewer_tokens[i % 2])
        for j in range(0, n, VIEWERS_PER_PROCESS):
            chunk = creds[j:j + VIEWERS_PER_PROCESS]
            shared = ctx.Array("d", len(chunk) * FIELDS, lock=False)
            p = ctx.Process(target=viewer_process, daemon=True,
                            args=(kind, rig.progs["stubs"], rig.target, rig.port, chunk, shared, stop, ready, out))
            p.start()
            groups.append((kind, p, shared, len(chunk)))
    deadline = time.monotonic() + 60
    while ready.value < len(groups) and time.monotonic() < deadline:
        time.sleep(0.1)
    # Every viewer served once (or 10 s), then 2 s more before measuring.
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        if all(shared[i * FIELDS] > 0 for _, _, shared, n in groups for i in range(n)):
            break
        time.sleep(0.2)
    pause(2)
    snap = lambda: [list(shared[:]) for _, _, shared, _ in groups]  # noqa: E731
    log(f"phase 1: {a.seconds:.0f} s with {a.viewers} viewers")
    a0 = snap()
    with Window(rig, [p.pid for _, p, _, _ in groups]) as watched:
        time.sleep(a.seconds)
    a1 = snap()
    stop.set()
    errors = collections.defaultdict(list)
    for _ in groups:
        try:
            r = out.get(timeout=30)
            errors[r["kind"]] += r["errors"]
        except Exception:
            break
    for _, p, _, _ in groups:
        p.join(10)
        if p.is_alive():
            p.terminate()
    dt = watched.result["seconds"]
    kinds = {}
    for kind in counts:
        rows = []  # per viewer: the window's deltas
        for g, (k, _, _, n) in enumerate(groups):
            if k != kind:
                continue
            for i in range(n):
                b, e = a0[g][i * FIELDS:(i + 1) * FIELDS], a1[g][i * FIELDS:(i + 1) * FIELDS]
                rows.append({"updates": e[0] - b[0], "bytes": e[1] - b[1], "errors_window": e[2] - b[2],
                             "errors": e[2], "extra_end": e[3], "extra": e[3] - b[3],
                             "latency_sum": e[4] - b[4], "latency_max": e[5]})
        if not rows:
            continue
        per_s = [r["updates"] / dt for r in rows]
        k = {"viewers": len(rows), "expected_per_s": EXPECTED_PER_S[kind],
             "updates_per_s_per_viewer": statistics.fmean(per_s), "updates_per_s_slowest_viewer": min(per_s),
             "bytes_per_s_per_viewer": statistics.fmean(r["bytes"] for r in rows) / dt,
             "errors": int(sum(r["errors"] for r in rows)), "error_examples": errors.get(kind, [])[:3]}
        if kind == "status":
            k["skipped_max"] = int(max(r["extra_end"] for r in rows))
        elif kind == "results":
            k["dropped_max"] = int(max(r["extra_end"] for r in rows))
        elif kind == "preview":
            n_prev = sum(r["updates"] for r in rows)
            k["latency_ms_mean"] = 1000 * sum(r["latency_sum"] for r in rows) / max(1, n_prev)
            k["latency_ms_max"] = 1000 * max(r["latency_max"] for r in rows)
        else:
            k["thumbnails_per_s_per_viewer"] = statistics.fmean(r["extra"] for r in rows) / dt
            k["thumbnails_expected_per_s"] = CAMERAS / 0.5
        kinds[kind] = k
    w0, w1 = without.result, watched.result
    r = {"viewers": a.viewers, "mix": counts, "seconds": a.seconds, "without": w0, "with": w1, "kinds": kinds,
         "cpu_added_cores": w1["cpu_cores"] - w0["cpu_cores"],
         "rss_added_mb": w1["rss_mb_mean"] - w0["rss_mb_mean"]}
    checks.add("phase1.no_set_lost_without_viewers", w0["sets"]["sets_lost"] == 0, str(w0["sets"]))
    checks.add("phase1.no_set_lost_with_viewers", w1["sets"]["sets_lost"] == 0, str(w1["sets"]))
    for kind, k in kinds.items():
        checks.add(f"phase1.{kind}_viewers_served", k["errors"] == 0 and k["updates_per_s_slowest_viewer"] > 0,
                   f"{k['updates_per_s_per_viewer']:.2f}/s per viewer (slowest {k['updates_per_s_slowest_viewer']:.2f}), "
                   f"{k['errors']} errors {k['error_examples'][:1]}")
    checks.add("phase1.daemon_up", rig.alive())
    return r
