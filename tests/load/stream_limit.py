"""Phase 4: a client that opens streams without reading until the daemon refuses: WatchStatus
streams from one viewer (half of service.max_streams), a second viewer (three quarters), the
operators (all); then /api/events streams until 503 (48), then idle connections and slow request
bodies on the web port. Other clients must still be served and the session lose nothing."""
import time

from harness import (WEB_MAX_VIEWERS, WEB_THREADS, Sampler, close_all, first_message_within, fmt, log,
                     pause, quiet_baseline, served, sets_lost, settle)
from wire import (H2_PREFACE, H2_SETTINGS, events_request, h2_frame, http_request, http_status_of, read_head,
                  tcp_connect, unix_connect)


def open_until_refused(rig, client, limit, kind="status"):
    """Opens streams on `client` (one connection), reading each one's first message and nothing
    after, until one is refused. Returns (streams, refusal "CODE: details" or None)."""
    streams = []
    while len(streams) < limit:
        s = client.watch_status(rate_hz=50, seconds=900) if kind == "status" else \
            client.watch_results(seconds=900)
        try:
            next(s)
        except StopIteration:
            return streams, "no message and no error"
        except rig.hc.RpcError as e:
            return streams, str(e)
        streams.append(s)
    return streams, None


def idle_connections_until_unserved(rig, cookie, most=100, probe_timeout=2.0):
    """Opens TCP connections to the page that send nothing, probing /api/status after each.
    Returns (idle sockets, how many were open when the probe went unanswered or None)."""
    idle = []
    for _ in range(most):
        idle.append(tcp_connect(rig.port))
        status, _, _ = http_request(rig.port, "GET", "/api/status", headers={"Cookie": cookie},
                                    timeout=probe_timeout)
        if status != 200:
            return idle, len(idle)
    return idle, None


def idle_connections_test(rig, cookie):
    """Idle connections until the page goes unanswered; then, with them held open, how long
    until the page answers again by itself (the server drops idle ones after its keep-alive
    timeout), and after they close."""
    idle, unserved_at = idle_connections_until_unserved(rig, cookie)
    r = {"opened": len(idle), "page_unanswered_at": unserved_at, "cookie_needed": False}
    if unserved_at is not None:
        r["page_back_by_itself_after_s"] = page_back_within(rig, cookie)
    close_all(idle)
    r["page_back_after_close_s"] = page_back_within(rig, cookie)
    return r


def slow_bodies_test(rig, cookie, seconds, probe_timeout=2.0):
    """WEB_THREADS connections each POST /login (no cookie) declaring a 10^14-byte body and
    sending a byte of it every 2 s, for `seconds`: how often the page answered meanwhile, each
    probe given probe_timeout as the idle connections' are (1 s missed once in a fresh clone's
    make test with a render beside it, load 5 on 2 cores)."""
    head = (b"POST /login HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/x-www-form-urlencoded\r\n"
            b"Content-Length: 100000000000000\r\n\r\ntoken=")
    conns = []
    for _ in range(WEB_THREADS):
        s = tcp_connect(rig.port)
        s.sendall(head)
        conns.append(s)
    answered, asked, closed_by_server, unanswered = 0, 0, 0, []
    t0 = last_byte = time.monotonic()
    while time.monotonic() - t0 < seconds:
        if time.monotonic() - last_byte >= 2:
            last_byte = time.monotonic()
            for s in conns:
                try:
                    s.sendall(b"a")
                except OSError:
                    closed_by_server += 1
        status, _, took = http_request(rig.port, "GET", "/api/status", headers={"Cookie": cookie},
                                       timeout=probe_timeout)
        asked += 1
        answered += status == 200
        if status != 200:  # when, what and how long: a failure says which probe it was
            unanswered.append({"at_s": round(time.monotonic() - t0, 2), "status": status, "seconds": round(took, 3)})
        time.sleep(0.5)
    close_all(conns)
    return {"connections": len(conns), "seconds": seconds, "probe_timeout_s": probe_timeout,
            "probes": asked, "answered": answered,
            "unanswered": unanswered, "send_failures": closed_by_server, "page_back_after_close_s": page_back_within(rig, cookie)}


def page_back_within(rig, cookie, seconds=15.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < seconds:
        status, _, _ = http_request(rig.port, "GET", "/api/status", headers={"Cookie": cookie}, timeout=1)
        if status == 200:
            return time.monotonic() - t0
        time.sleep(0.2)
    return None


def phase_stream_limit(rig, a, checks, cookies):
    m = a.max_streams
    per_caller, viewer_cap = max(1, m // 2), max(1, m - m // 4)
    base_threads, base_fds = quiet_baseline(rig.proc)
    c0 = rig.counters()
    r_rss0 = rig.proc.rss_mb()
    sampler = Sampler(rig.proc, 0.25)
    sampler.start()
    cookie = cookies["carol"][0]
    r = {"max_streams": m, "expected": {"per_caller": per_caller, "viewers": viewer_cap, "all": m},
         "baseline": {"threads": base_threads, "fds": base_fds}}
    hc = rig.hc
    log(f"phase 4: one viewer opens WatchStatus streams until refused (service.max_streams {m})")
    alice = hc.Client(rig.target, token=rig.tokens["alice"], timeout=10)
    carol = hc.Client(rig.target, token=rig.tokens["carol"], timeout=10)
    bob = hc.Client(rig.target, token=rig.tokens["bob"], timeout=10)
    eve = hc.Client(rig.target, token=rig.tokens["eve"], timeout=10)
    mine, why_a = open_until_refused(rig, alice, m + 8)
    theirs, why_c = open_until_refused(rig, carol, m + 8)
    r["one_viewer"] = {"opened": len(mine), "refusal": why_a}
    r["second_viewer"] = {"opened": len(theirs), "refusal": why_c}
    log(f"phase 4: viewer alice {len(mine)} ({why_a}); viewer carol {len(theirs)} ({why_c})")
    r["served_while_viewers_full"] = served(rig, cookie)
    ops_status, why_b1 = open_until_refused(rig, bob, 1)
    ops_results, why_e1 = open_until_refused(rig, eve, 1, kind="results")
    r["operators_streams_while_viewers_full"] = {"bob WatchStatus": len(ops_status) == 1 or why_b1,
                                                 "eve WatchResults": len(ops_results) == 1 or why_e1}
    more, why_b = open_until_refused(rig, bob, m + 8)
    opened = len(mine) + len(theirs) + len(ops_status) + len(ops_results) + len(more)
    r["operator"] = {"opened": len(more), "refusal": why_b}
    r["streams_open"] = opened
    log(f"phase 4: operators {len(ops_status) + len(ops_results) + len(more)} more ({why_b}); {opened} open")
    pause(5)  # 50 Hz streams nobody reads
    r["served_with_all_streams_open"] = served(rig, cookie)
    r["threads_with_all_streams_open"] = rig.proc.threads()
    rss = r["rss_mb_by_step"] = {"before": r_rss0, "all_grpc_streams_open_5_s": rig.proc.rss_mb()}
    all_streams = mine + theirs + ops_status + ops_results + more
    close_all(all_streams)
    close_all([alice, carol, bob, eve])
    r["grpc_back"] = settle(rig.proc, base_threads, base_fds)
    rss["grpc_streams_closed"] = rig.proc.rss_mb()

    log(f"phase 4: /api/events streams that are never read, until refused")
    events, refusal = [], None
    for _ in range(WEB_MAX_VIEWERS + 16):
        s = tcp_connect(rig.port)
        s.sendall(events_request(cookie))
        head = read_head(s)
        status = http_status_of(head)
        if status == 200:
            events.append(s)  # never read again
            continue
        rest = head
        try:
            s.settimeout(2)
            rest += s.recv(4096)
        except OSError:
            pass
        s.close()
        refusal = f"{status}: " + rest.split(b"\r\n\r\n", 1)[-1][:200].decode("utf-8", "replace")
        break
    r["web_events"] = {"opened": len(events), "refusal": refusal, "expected": WEB_MAX_VIEWERS}
    rss["event_streams_open"] = rig.proc.rss_mb()
    log(f"phase 4: {len(events)} event streams, then {refusal}")
    pause(3)
    r["served_with_event_streams_open"] = served(rig, cookie)
    r["idle_connections_with_event_streams"] = idle_connections_test(rig, cookie)
    log(f"phase 4: with {len(events)} event streams open: {r['idle_connections_with_event_streams']}")
    close_all(events)
    pause(3)
    r["idle_connections_alone"] = idle_connections_test(rig, cookie)
    log(f"phase 4: without event streams: {r['idle_connections_alone']}")
    rss["event_streams_closed"] = rig.proc.rss_mb()
    r["slow_bodies"] = slow_bodies_test(rig, cookie, 6 if a.quick else 20)
    rss["slow_bodies_closed"] = rig.proc.rss_mb()
    log(f"phase 4: {r['slow_bodies']}")

    log("phase 4: 200 gRPC connections that open no stream")
    grpc_idle = []
    for _ in range(200):
        s = unix_connect(rig.d.socket)
        s.sendall(H2_PREFACE + h2_frame(H2_SETTINGS, 0, 0))
        grpc_idle.append(s)
    pause(1)
    r["grpc_idle_connections"] = {"opened": len(grpc_idle), "fds": rig.proc.fds(), "served": served(rig, cookie),
                                  "new_stream_served": first_message_within(rig)}
    rss["grpc_idle_connections_open"] = rig.proc.rss_mb()
    close_all(grpc_idle)
    r["back"] = settle(rig.proc, base_threads, base_fds)
    r["daemon"] = sampler.stop()
    c1 = rig.counters()
    r["sets"] = sets_lost(c0, c1)
    rss["end"] = rig.proc.rss_mb()
    log("phase 4: RSS (MB) " + ", ".join(f"{k} {v:.0f}" for k, v in rss.items()))

    def all_served(got):
        return all(v is True for v in got.values())

    checks.add("phase4.no_set_lost", r["sets"]["sets_lost"] == 0, str(r["sets"]))
    checks.add("phase4.daemon_up", rig.alive())
    checks.add("phase4.one_caller_refused_at_half", len(mine) == per_caller and (why_a or "").startswith(
        "RESOURCE_EXHAUSTED"), f"{len(mine)} opened (expected {per_caller}), then {why_a}")
    checks.add("phase4.viewers_refused_at_three_quarters",
               len(mine) + len(theirs) == viewer_cap and (why_c or "").startswith("RESOURCE_EXHAUSTED"),
               f"{len(mine) + len(theirs)} viewer streams (expected {viewer_cap}), then {why_c}")
    checks.add("phase4.operators_get_the_last_quarter",
               all(v is True for v in r["operators_streams_while_viewers_full"].values()),
               str(r["operators_streams_while_viewers_full"]))
    checks.add("phase4.all_refused_at_max_streams",
               opened == m and (why_b or "").startswith("RESOURCE_EXHAUSTED"),
               f"{opened} open (expected {m}), then {why_b}")
    checks.add("phase4.served_while_streams_full",
               all_served(r["served_while_viewers_full"]) and all_served(r["served_with_all_streams_open"]),
               f"{r['served_while_viewers_full']} / {r['served_with_all_streams_open']}")
    checks.add("phase4.grpc_threads_and_fds_back", r["grpc_back"]["back"], str(r["grpc_back"]))
    checks.add("phase4.web_events_refused_at_48", len(events) == WEB_MAX_VIEWERS and (refusal or "").startswith(
        "503"), f"{len(events)} opened, then {refusal}")
    checks.add("phase4.page_served_while_48_event_streams_open", all_served(r["served_with_event_streams_open"]),
               str(r["served_with_event_streams_open"]))
    for key, what in (("idle_connections_with_event_streams", "with 48 event streams open"),
                      ("idle_connections_alone", "no event stream, no cookie")):
        got = r[key]
        back = got.get("page_back_by_itself_after_s")
        checks.add(f"phase4.page_served_despite_idle_connections_{'after_streams' if 'with' in key else 'alone'}",
                   got["page_unanswered_at"] is None,
                   f"{what}: /api/status unanswered (2 s) once {got['page_unanswered_at']} idle TCP connections "
                   f"were open; answered again {fmt(back)} s later with them still open")
    sb = r["slow_bodies"]
    checks.add("phase4.page_served_despite_slow_bodies", sb["answered"] == sb["probes"],
               f"{sb['connections']} POST /login with a 10^14-byte Content-Length, a byte every 2 s, no cookie: "
               f"/api/status answered {sb['answered']} of {sb['probes']} times ({sb['probe_timeout_s']} s each) "
               f"in {sb['seconds']} s"
               + (f"; unanswered: {sb['unanswered']}" if sb["unanswered"] else ""))
    checks.add("phase4.grpc_served_with_200_idle_connections",
               all_served(r["grpc_idle_connections"]["served"]) and r["grpc_idle_connections"]["new_stream_served"],
               str(r["grpc_idle_connections"]))
    checks.add("phase4.threads_and_fds_back", r["back"]["back"], str(r["back"]))
    return r
