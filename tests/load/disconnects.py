"""Phase 2: streams dropped abruptly, again and again: a WatchStatus or WatchResults cancelled, or
its channel closed, or its socket closed unread (a hand-made HTTP/2 call); an /api/events stream
closed unread or reset. Afterwards the daemon's threads and fds must come back to within MARGIN
of before, and new streams of each kind must be served."""
import collections
import random
import socket
import struct
import threading
import time

from harness import Sampler, first_event_within, first_message_within, log, quiet_baseline, sets_lost, settle
from wire import events_request, h2_call, tcp_connect, unix_connect


DISCONNECTS = ("grpc-status-cancel", "grpc-results-cancel", "grpc-status-channel-closed",
               "h2-status-socket-closed-unread", "h2-results-socket-closed-unread",
               "web-events-closed-unread", "web-events-reset")


def disconnect_once(rig, kind, delay, rng, cookie):
    """One stream opened and dropped after `delay` s. Returns "accepted", "refused: ..." or
    "unknown" (not read before the drop)."""
    hc = rig.hc
    token = rig.tokens[rng.choice(("alice", "carol"))]
    if kind.startswith("grpc-"):
        c = hc.Client(rig.target, token=token, timeout=5)
        try:
            s = c.watch_status(rate_hz=50) if "status" in kind else c.watch_results(components=["cameras"])
            seen = "unknown"
            if rng.random() < 0.5:
                try:
                    next(s)
                    seen = "accepted"
                except hc.RpcError as e:
                    return "refused: " + str(e)[:120]
            time.sleep(delay)
            if kind.endswith("cancel"):
                s.cancel()
            return seen
        finally:
            c.close()  # with a call open: the channel cancels it and closes the connection
    if kind.startswith("h2-"):
        from handscan.v1 import monitor_pb2, results_pb2
        if "status" in kind:
            call = h2_call("/handscan.v1.Monitor/WatchStatus",
                           monitor_pb2.WatchStatusRequest(rate_hz=50).SerializeToString(), token)
        else:
            call = h2_call("/handscan.v1.Results/WatchResults",
                           results_pb2.WatchResultsRequest(components=[results_pb2.COMPONENT_CAMERAS])
                           .SerializeToString(), token)
        s = unix_connect(rig.d.socket)
        s.sendall(call)
        time.sleep(delay)
        s.close()  # unread: whatever the daemon sent is in our receive buffer
        return "unknown"
    s = tcp_connect(rig.port)
    s.sendall(events_request(cookie))
    time.sleep(delay)
    if kind.endswith("reset"):
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # RST, not FIN
    s.close()
    return "unknown"


def phase_disconnects(rig, a, checks, cookie):
    base_threads, base_fds = quiet_baseline(rig.proc)
    c0 = rig.counters()
    log(f"phase 2: {a.disconnects} abrupt disconnects (baseline {base_threads} threads, {base_fds} fds)")
    rng = random.Random(a.seed + 2)
    plan = [(DISCONNECTS[i % len(DISCONNECTS)], rng.uniform(0.0, 0.5)) for i in range(a.disconnects)]
    rng.shuffle(plan)
    outcomes = collections.defaultdict(collections.Counter)
    failures = []
    lock = threading.Lock()
    work = iter(plan)

    def worker(seed):
        r = random.Random(seed)
        while True:
            with lock:
                item = next(work, None)
            if item is None:
                return
            kind, delay = item
            try:
                got = disconnect_once(rig, kind, delay, r, cookie)
            except Exception as e:  # noqa: BLE001  a refused connection is a result, not a crash
                got = "error: " + repr(e)[:120]
                failures.append((kind, got))
            with lock:
                outcomes[kind][got.split(":")[0]] += 1
                if got.startswith("refused"):
                    failures.append((kind, got))

    sampler = Sampler(rig.proc, 0.1)
    sampler.start()
    t0 = time.monotonic()
    workers = [threading.Thread(target=worker, args=(a.seed * 100 + i,), daemon=True) for i in range(8)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(600)
    took = time.monotonic() - t0
    during = sampler.stop()
    back = settle(rig.proc, base_threads, base_fds)
    c1 = rig.counters()
    t_sub = time.monotonic()
    while c1["subscribers"] > c0["subscribers"] and time.monotonic() - t_sub < 10:
        time.sleep(0.25)  # the page's own subscription ends once its last event stream is found gone
        c1 = rig.counters()
    status_ok = True
    try:
        rig.alice.status()
    except rig.hc.RpcError as e:
        status_ok = False
        log(f"GetStatus after the disconnects: {e}")
    new_status = first_message_within(rig)
    new_results = first_message_within(rig, results=True)
    new_events = first_event_within(rig, cookie)
    lost = sets_lost(c0, c1)
    r = {"disconnects": a.disconnects, "seconds": took, "by_kind": {k: dict(v) for k, v in outcomes.items()},
         "problems": failures[:10], "baseline": {"threads": base_threads, "fds": base_fds},
         "peak": {"threads": during["threads_max"], "fds": during["fds_max"]}, "after": back,
         "status_answers": status_ok, "new_watch_status_served": new_status,
         "new_watch_results_served": new_results, "new_event_stream_served": new_events,
         "subscribers": [c0["subscribers"], c1["subscribers"]], "sets": lost}
    checks.add("phase2.no_set_lost", lost["sets_lost"] == 0, str(lost))
    checks.add("phase2.daemon_up", rig.alive())
    checks.add("phase2.threads_and_fds_back", back["back"],
               f"threads {base_threads} -> peak {during['threads_max']} -> {back['threads']}, "
               f"fds {base_fds} -> peak {during['fds_max']} -> {back['fds']} after {back['seconds']:.1f} s")
    checks.add("phase2.result_subscribers_back", c1["subscribers"] <= c0["subscribers"],
               f"{c0['subscribers']} -> {c1['subscribers']} (waited up to 10 s)")
    checks.add("phase2.still_served", status_ok and new_status and new_results and new_events,
               f"GetStatus {status_ok}, WatchStatus {new_status}, WatchResults {new_results}, "
               f"/api/events {new_events}")
    checks.add("phase2.no_disconnect_failed_to_open", not failures, str(failures[:3]))
    return r
