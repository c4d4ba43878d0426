"""Phase 3: invalid or unauthenticated calls at a rate (1,000 a second by default): gRPC calls
with no token, a wrong one, a viewer's on Control, another operator's while control is held,
malformed arguments, unknown methods and undecodable requests; the web page's URLs without a
cookie, without the CSRF token, with bad JSON, wrong sign-ins; garbage bytes on both ports. Every
call must get a clear error (its code, a message that starts with the field and echoes at most a
short value), while well-behaved clients are still served and the session loses nothing."""
import collections
import http.client
import json
import multiprocessing
import random
import socket
import threading
import time
import urllib.parse

from harness import CLEAR_MESSAGE_CHARS, RATE_HZ, Window, clear_message, grpc_modules, log, printable
from wire import (H2_GOAWAY, H2_HEADERS, H2_PREFACE, H2_RST_STREAM, H2_SETTINGS, h2_frame, h2_frame_types,
                  h2_grpc_headers, h2_grpc_message, http_request, http_status_of, tcp_connect, unix_connect)


def grpc_cases(grpc, tokens, rng):
    """(name, service, method, request or bytes, metadata, expected codes, field or None)."""
    from handscan.v1 import control_pb2 as cp, monitor_pb2 as mp, results_pb2 as rp
    bearer = lambda t: (("authorization", "Bearer " + t),)  # noqa: E731
    none = ()
    wrong = bearer("".join(rng.choice("0123456789abcdef") for _ in range(64)))
    viewer, op, other = bearer(tokens["alice"]), bearer(tokens["bob"]), bearer(tokens["eve"])
    ctl = "\x01\x1b[2J\x7f"
    long_name = ctl + "n" * 10000
    U, P, F, I, N = ("UNAUTHENTICATED",), ("PERMISSION_DENIED",), ("FAILED_PRECONDITION",), \
        ("INVALID_ARGUMENT",), ("NOT_FOUND",)
    C, M, R = "handscan.v1.Control", "handscan.v1.Monitor", "handscan.v1.Results"
    return [
        # No token, a wrong one, another scheme, a huge one.
        ("no-token GetStatus", M, "GetStatus", mp.GetStatusRequest(), none, U, None),
        ("no-token WatchStatus", M, "WatchStatus", mp.WatchStatusRequest(rate_hz=10), none, U, None),
        ("no-token StartSession", C, "StartSession", cp.StartSessionRequest(name="x", rate_hz=30), none, U, None),
        ("wrong-token GetStatus", M, "GetStatus", mp.GetStatusRequest(), wrong, U, None),
        ("wrong-token GetPreview", R, "GetPreview", rp.GetPreviewRequest(camera="0"), wrong, U, None),
        ("wrong-token WatchResults", R, "WatchResults", rp.WatchResultsRequest(), wrong, U, None),
        ("wrong-token StopSession", C, "StopSession", cp.StopSessionRequest(), wrong, U, None),
        ("basic-scheme GetRig", C, "GetRig", cp.GetRigRequest(), (("authorization", "Basic YWxpY2U6eA=="),), U, None),
        ("huge-token GetStatus", M, "GetStatus", mp.GetStatusRequest(), bearer("A" * 6000), U, None),
        # A viewer's token on operator calls.
        ("viewer StopSession", C, "StopSession", cp.StopSessionRequest(), viewer, P, None),
        ("viewer SetTriggerRate", C, "SetTriggerRate", cp.SetTriggerRateRequest(rate_hz=5), viewer, P, None),
        ("viewer Trigger", C, "Trigger", cp.TriggerRequest(count=1), viewer, P, None),
        ("viewer TakeControl(force)", C, "TakeControl", cp.TakeControlRequest(force=True), viewer, P, None),
        ("viewer StartSession", C, "StartSession", cp.StartSessionRequest(name="v", rate_hz=30), viewer, P, None),
        ("viewer GetRig", C, "GetRig", cp.GetRigRequest(), viewer, P, None),
        ("viewer ListSessions", C, "ListSessions", cp.ListSessionsRequest(), viewer, P, None),
        ("viewer Check", C, "Check", cp.CheckRequest(), viewer, P, None),
        ("viewer SetCameraSettings", C, "SetCameraSettings", cp.SetCameraSettingsRequest(exposure_us=100),
         viewer, P, None),
        # Another operator while bob's session holds control.
        ("other-operator StopSession", C, "StopSession", cp.StopSessionRequest(), other, F, None),
        ("other-operator SetTriggerRate", C, "SetTriggerRate", cp.SetTriggerRateRequest(rate_hz=RATE_HZ),
         other, F, None),
        ("other-operator Trigger", C, "Trigger", cp.TriggerRequest(count=1), other, F, None),
        ("other-operator TakeControl", C, "TakeControl", cp.TakeControlRequest(), other, F, None),
        # Malformed arguments, from the operator who holds control.
        ("rate -1", C, "SetTriggerRate", cp.SetTriggerRateRequest(rate_hz=-1), op, I, "rate_hz"),
        ("rate 1e9", C, "SetTriggerRate", cp.SetTriggerRateRequest(rate_hz=1e9), op, I, "rate_hz"),
        ("rate nan", C, "SetTriggerRate", cp.SetTriggerRateRequest(rate_hz=float("nan")), op, I, "rate_hz"),
        ("rate inf", C, "SetTriggerRate", cp.SetTriggerRateRequest(rate_hz=float("inf")), op, I, "rate_hz"),
        ("trigger 2^32-1", C, "Trigger", cp.TriggerRequest(count=2**32 - 1), op, I, "count"),
        ("start empty name", C, "StartSession", cp.StartSessionRequest(name="", rate_hz=30), op, I, "name"),
        ("start 10 kB name with control characters", C, "StartSession",
         cp.StartSessionRequest(name=long_name, rate_hz=30), op, I, "name"),
        ("start rate -5", C, "StartSession", cp.StartSessionRequest(name="x", rate_hz=-5), op, I, "rate_hz"),
        ("start frames 2^63", C, "StartSession", cp.StartSessionRequest(name="x", rate_hz=30, frames=2**63),
         op, I, "frames"),
        ("start duration -1", C, "StartSession", cp.StartSessionRequest(name="x", rate_hz=30, duration_s=-1),
         op, I, "duration_s"),
        ("start 100 metadata keys", C, "StartSession",
         cp.StartSessionRequest(name="x", rate_hz=30, metadata={f"k{i}": "v" for i in range(100)}), op, I,
         "metadata"),
        ("start 10 kB stage name", C, "StartSession",
         cp.StartSessionRequest(name="x", rate_hz=30, stages=[long_name]), op, I, "stages[0]"),
        ("start 10 kB metadata key", C, "StartSession",
         cp.StartSessionRequest(name="x", rate_hz=30, metadata={long_name: "v"}), op, I, "metadata"),
        ("settings exposure -1", C, "SetCameraSettings", cp.SetCameraSettingsRequest(exposure_us=-1), op, I,
         "exposure_us"),
        ("settings 10 kB camera name", C, "SetCameraSettings",
         cp.SetCameraSettingsRequest(cameras=[long_name], exposure_us=100), op, I, "cameras[0]"),
        ("check rate -1", C, "Check", cp.CheckRequest(rate_hz=-1), op, I, "rate_hz"),
        ("session ../..", C, "GetSession", cp.GetSessionRequest(name="../../etc"), op, I, "name"),
        ("session 10 kB name", C, "GetSession", cp.GetSessionRequest(name=long_name), op, I + N, "name"),
        ("release control while running", C, "ReleaseControl", cp.ReleaseControlRequest(), op, F, None),
        ("preview 10 kB camera name", R, "GetPreview", rp.GetPreviewRequest(camera=long_name), viewer, I,
         "camera"),
        ("preview cam_99", R, "GetPreview", rp.GetPreviewRequest(camera="cam_99"), viewer, I, "camera"),
        ("preview quality 1000", R, "GetPreview", rp.GetPreviewRequest(camera="0", quality=1000), viewer, I,
         "quality"),
        ("preview max_width -5", R, "GetPreview", rp.GetPreviewRequest(camera="0", max_width=-5), viewer, I,
         "max_width"),
        ("mesh seq 2^64-1", R, "GetMesh", rp.GetMeshRequest(seq=2**64 - 1), viewer, N + F, None),
        ("watch status rate -1", M, "WatchStatus", mp.WatchStatusRequest(rate_hz=-1), viewer, I, "rate_hz"),
        ("watch status rate 1e9", M, "WatchStatus", mp.WatchStatusRequest(rate_hz=1e9), viewer, I, "rate_hz"),
        ("watch results queue 1e9", R, "WatchResults", rp.WatchResultsRequest(queue=10**9), viewer, I, "queue"),
        ("watch results component 99", R, "WatchResults", rp.WatchResultsRequest(components=[99]), viewer, I,
         "components[0]"),
        # Not the API at all: an unknown method, bytes that are no protobuf (0x0f: wire type 7).
        ("unknown method", C, "Nope", b"", op, ("UNIMPLEMENTED",), None),
        ("undecodable request", C, "SetTriggerRate", b"\x0f" + bytes(rng.randrange(256) for _ in range(64)), op,
         ("INTERNAL", "INVALID_ARGUMENT", "UNIMPLEMENTED"), None),
    ]


STREAMING = {"WatchStatus", "WatchResults"}


# Refused by gRPC itself before any handscan code runs: its status, with no message.
LIBRARY_CASES = {"unknown method", "undecodable request"}


# What gRPC's client says when an answer's metadata (the error message) is over its 8 kB
# limit; every call whose answer came next on that connection gets it too.
METADATA_TOO_LARGE = "received initial metadata size exceeds limit"
OVER_LIMIT = "answer's metadata over gRPC's 8 kB client limit"
OWN_OVER_LIMIT = "its own error message over gRPC's 8 kB client limit"
COLLATERAL = "ended by another call's oversized error on the same connection"


def grpc_flood_process(stubs, target, tokens, rate, seconds, start_at, seed, out):
    """Issues the cases of grpc_cases at random, `rate` a second for `seconds` from `start_at`
    (time.time()), with futures; puts {case: {code: n}, ...} on `out`."""
    grpc, _ = grpc_modules(stubs)
    rng = random.Random(seed)
    cases = grpc_cases(grpc, tokens, rng)
    channel = grpc.insecure_channel(target)  # one client, gRPC's default limits, as a user has
    ident = lambda b: b  # noqa: E731
    calls = []
    for name, service, method, req, md, expected, field in cases:
        raw = isinstance(req, bytes)
        path = f"/{service}/{method}"
        make = channel.unary_stream if method in STREAMING else channel.unary_unary
        callable_ = make(path, request_serializer=ident, response_deserializer=ident)
        calls.append((name, callable_, req if raw else req.SerializeToString(), md, expected, field,
                      method in STREAMING))
    codes = collections.defaultdict(collections.Counter)
    examples = {}
    lock = threading.Lock()
    slots = threading.Semaphore(512)
    done_at = [0.0]

    def finished(case, f):
        name, _, _, _, expected, field, _ = case
        try:
            code = f.code()
            details = f.details() or ""
        except Exception as e:  # noqa: BLE001
            code, details = None, repr(e)
        cname = code.name if code is not None else "NONE"
        problem = None
        if code == grpc.StatusCode.OK:
            problem = "accepted"
        elif cname == "RESOURCE_EXHAUSTED" and details == METADATA_TOO_LARGE:
            problem = OVER_LIMIT  # its own answer's, or another's on the connection: phase_bad_calls says
        elif cname not in expected:
            problem = "unexpected code"
        elif name in LIBRARY_CASES and not details:
            pass
        elif not clear_message(details):
            problem = "unclear message"
        elif field and cname == "INVALID_ARGUMENT" and not details.startswith(field):
            problem = "message does not start with the field"
        with lock:
            codes[name][cname] += 1
            if problem:
                codes[name]["problem: " + problem] += 1
                if name not in examples:
                    examples[name] = f"{cname}: {details[:160]!r} (len {len(details)})"
            done_at[0] = time.monotonic()
        slots.release()

    while time.time() < start_at:
        time.sleep(0.01)
    t0 = time.monotonic()
    issued = 0
    stalled = 0
    while True:
        now = time.monotonic()
        if now - t0 >= seconds:
            break
        due = int(rate * (now - t0)) - issued
        for _ in range(min(due, 256)):
            if not slots.acquire(timeout=0.2):
                stalled += 1
                break
            case = calls[rng.randrange(len(calls))]
            _, c, req, md, _, _, streaming = case
            if streaming:
                f = c(req, timeout=3, metadata=md)
            else:
                f = c.future(req, timeout=3, metadata=md)
            f.add_done_callback(lambda f, case=case: finished(case, f))
            issued += 1
        time.sleep(0.002)
    for _ in range(512):  # every call answered (their deadline is 3 s)
        slots.acquire(timeout=5)
    channel.close()
    out.put({"lane": "grpc", "issued": issued, "stalled": stalled, "active_seconds": now - t0,
             "seconds": max(done_at[0], now) - t0,
             "codes": {k: dict(v) for k, v in codes.items()}, "examples": examples})


def web_cases(cookies):
    """(name, method, path, body, headers, expected statuses)."""
    def who(name, csrf=True, json_body=True):
        cookie, token = cookies[name]
        h = {"Cookie": cookie}
        if csrf:
            h["X-CSRF-Token"] = token
        if json_body:
            h["Content-Type"] = "application/json"
        return h
    bob = who("bob")
    return [
        ("no cookie /api/status", "GET", "/api/status", None, {}, {401}),
        ("no cookie /api/events", "GET", "/api/events", None, {}, {401}),
        ("no cookie /api/thumb/0", "GET", "/api/thumb/0", None, {}, {401}),
        ("made-up cookie", "GET", "/api/status", None, {"Cookie": "hs_session=" + "0" * 64}, {401}),
        ("garbage cookie", "GET", "/api/rig", None, {"Cookie": "hs_session=%00;;==" + "z" * 4000}, {400, 401, 431}),
        ("viewer stop", "POST", "/api/control/stop", "{}", who("alice"), {403}),
        ("viewer rate", "POST", "/api/control/rate", json.dumps({"rate_hz": 5}), who("alice"), {403}),
        ("operator without CSRF", "POST", "/api/control/stop", "{}", who("bob", csrf=False), {403}),
        ("operator wrong CSRF", "POST", "/api/control/rate", json.dumps({"rate_hz": RATE_HZ}),
         {**bob, "X-CSRF-Token": "0" * 64}, {403}),
        ("other operator stop", "POST", "/api/control/stop", "{}", who("eve"), {409}),
        ("rate -1", "POST", "/api/control/rate", json.dumps({"rate_hz": -1}), bob, {400}),
        ("rate 1e308", "POST", "/api/control/rate", json.dumps({"rate_hz": 1e308}), bob, {400}),
        ("rate string", "POST", "/api/control/rate", json.dumps({"rate_hz": "fast"}), bob, {400}),
        ("start 10 kB name with control characters", "POST", "/api/control/start",
         json.dumps({"name": "a\u0001" * 5000, "rate_hz": RATE_HZ}), bob, {400}),
        ("start not json", "POST", "/api/control/start", "not json", bob, {400}),
        ("start while running", "POST", "/api/control/start",
         json.dumps({"name": "second", "rate_hz": RATE_HZ, "record_frames": False}), bob, {409}),
        ("trigger 1e9", "POST", "/api/control/trigger", json.dumps({"count": 1e9}), bob, {400}),
        ("trigger -3", "POST", "/api/control/trigger", json.dumps({"count": -3}), bob, {400}),
        ("thumb 99999999999", "GET", "/api/thumb/99999999999", None, who("alice", False, False), {404}),
        ("camera -1", "GET", "/api/camera/-1", None, who("alice", False, False), {404}),
        ("unknown path", "GET", "/api/nothing", None, who("alice", False, False), {404}),
    ]


def web_flood_process(port, cookies, rate, seconds, start_at, seed, out):
    """web_cases at random from 16 keep-alive connections, `rate` a second; and one client that
    signs in with wrong tokens (braked to one every 2 s after the 5th)."""
    rng = random.Random(seed)
    cases = web_cases(cookies)
    statuses = collections.defaultdict(collections.Counter)
    examples = {}
    lock = threading.Lock()
    halt = threading.Event()
    threads_n = 16

    def record(name, status, body, expected, api):
        problem = None
        if not isinstance(status, int):
            problem = "no answer"
        elif status < 400:
            problem = "accepted"
        elif status not in expected:
            problem = "unexpected status"
        elif api and status in (400, 403, 409):
            try:
                err = json.loads(body)["error"]
                if not clear_message(err):
                    problem = "unclear message"
            except (ValueError, KeyError, TypeError):
                problem = "no {\"error\": ...} body"
        with lock:
            statuses[name][str(status)] += 1
            if problem:
                statuses[name]["problem: " + problem] += 1
                examples.setdefault(name, f"{status}: {body[:160]!r}")

    def lane(i):
        r = random.Random(seed * 31 + i)
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        per_thread = rate / threads_n
        t0, n = time.monotonic(), 0
        while not halt.is_set():
            name, method, path, body, headers, expected = cases[r.randrange(len(cases))]
            for attempt in (1, 2):  # a keep-alive connection the server closed: once more, on a new one
                try:
                    c.request(method, path, body=body, headers=headers)
                    resp = c.getresponse()
                    data = resp.read()
                    status = resp.status
                    if resp.getheader("Connection", "").lower() == "close":
                        c.close()
                    break
                except (OSError, http.client.HTTPException) as e:
                    status, data = repr(e)[:80], b""
                    c.close()
                    c = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
            record(name, status, data, expected, path.startswith("/api/"))
            n += 1
            halt.wait(max(0.0, t0 + n / per_thread - time.monotonic()))
        c.close()

    def wrong_sign_ins():
        while not halt.is_set():
            token = "".join(rng.choice("0123456789abcdef") for _ in range(64))
            status, data, _ = http_request(port, "POST", "/login", urllib.parse.urlencode({"token": token}),
                                           {"Content-Type": "application/x-www-form-urlencoded"}, timeout=10)
            record("wrong sign-in token", status, data, {401}, False)

    while time.time() < start_at:
        time.sleep(0.01)
    t0 = time.monotonic()
    threads = [threading.Thread(target=lane, args=(i,), daemon=True) for i in range(threads_n)]
    threads.append(threading.Thread(target=wrong_sign_ins, daemon=True))
    for t in threads:
        t.start()
    halt.wait(seconds)
    active = time.monotonic() - t0
    halt.set()
    for t in threads:
        t.join(15)
    out.put({"lane": "web", "active_seconds": active, "seconds": time.monotonic() - t0, "codes": {k: dict(v) for k, v in statuses.items()},
             "examples": examples})


def raw_cases(tokens, cookie):
    """(name, "grpc" or "web", bytes maker(rng))."""
    from handscan.v1 import monitor_pb2
    status_call = monitor_pb2.GetStatusRequest().SerializeToString()

    def rapid_reset(rng):  # HEADERS then RST_STREAM, 100 times on one connection (CVE-2023-44487)
        out = [H2_PREFACE, h2_frame(H2_SETTINGS, 0, 0)]
        for i in range(100):
            sid = 2 * i + 1
            out += [h2_grpc_headers(sid, "/handscan.v1.Monitor/GetStatus", tokens["alice"]),
                    h2_grpc_message(sid, status_call), h2_frame(H2_RST_STREAM, 0, sid, (8).to_bytes(4, "big"))]
        return b"".join(out)

    rnd = lambda rng, lo, hi: bytes(rng.randrange(256) for _ in range(rng.randint(lo, hi)))  # noqa: E731
    return [
        ("grpc random bytes", "grpc", lambda rng: rnd(rng, 1, 4096)),
        ("grpc preface then random bytes", "grpc", lambda rng: H2_PREFACE + rnd(rng, 1, 4096)),
        ("grpc HEADERS of garbage HPACK", "grpc",
         lambda rng: H2_PREFACE + h2_frame(H2_SETTINGS, 0, 0) + h2_frame(H2_HEADERS, 0x4, 1, rnd(rng, 8, 512))),
        ("grpc frame claiming 16 MB", "grpc",
         lambda rng: H2_PREFACE + h2_frame(H2_SETTINGS, 0, 0) + (0xFFFFFF).to_bytes(3, "big") + b"\x00\x00"
         + (1).to_bytes(4, "big") + rnd(rng, 1, 1024)),
        ("grpc 1,000 SETTINGS frames", "grpc", lambda rng: H2_PREFACE + h2_frame(H2_SETTINGS, 0, 0) * 1000),
        ("grpc 100 streams opened and reset", "grpc", rapid_reset),
        ("grpc HTTP/1.1 request", "grpc", lambda rng: b"GET / HTTP/1.1\r\nHost: x\r\n\r\n"),
        ("web random bytes", "web", lambda rng: rnd(rng, 1, 4096)),
        ("web control characters in the request line", "web", lambda rng: b"G\x00T /\x01\x1b HTTP/9.9\r\n\r\n"),
        ("web 100 kB header", "web",
         lambda rng: b"GET /api/status HTTP/1.1\r\nHost: x\r\nX-Junk: " + b"j" * 100000 + b"\r\n\r\n"),
        ("web Content-Length 10^14", "web",
         lambda rng: b"POST /login HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-www-form-urlencoded\r\n"
         b"Content-Length: 100000000000000\r\n\r\ntoken="),
        ("web bad chunked body", "web",
         lambda rng: b"POST /login HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n" + rnd(rng, 1, 64)),
        ("web path traversal", "web",
         lambda rng: b"GET /../../../../etc/passwd HTTP/1.1\r\nHost: x\r\nCookie: " + cookie.encode() + b"\r\n\r\n"),
    ]


def raw_exchange(kind, connect, payload, timeout=2.0):
    """Sends `payload` on a new connection and says what came back within `timeout`."""
    try:
        s = connect()
    except OSError as e:
        return "connect failed: " + type(e).__name__
    s.settimeout(timeout)
    data, ended = b"", None
    try:
        try:
            s.sendall(payload)
        except OSError as e:
            ended = "reset while sending" if isinstance(e, ConnectionResetError) else type(e).__name__
        while ended is None and len(data) < 262144:
            if kind == "web" and b"\r\n\r\n" in data:
                break
            chunk = s.recv(65536)
            if not chunk:
                ended = "closed"
                break
            data += chunk
    except socket.timeout:
        ended = ended or "held open"
    except OSError as e:
        ended = "reset" if isinstance(e, ConnectionResetError) else type(e).__name__
    finally:
        s.close()
    if kind == "web":
        status = http_status_of(data)
        if status is not None:
            return f"HTTP {status}"
        return ended or "no answer"
    types = h2_frame_types(data) if data.startswith(b"\x00") else []
    if H2_GOAWAY in types:
        return "GOAWAY"
    if data and not types:
        return "answered, not HTTP/2: " + data[:20].decode("latin-1") + ("; " + ended if ended else "")
    return (ended or "no answer") + (" after SETTINGS" if H2_SETTINGS in types else "")


def raw_flood_process(socket_path, port, tokens, cookie, rate, seconds, start_at, seed, out):
    cases = raw_cases(tokens, cookie)
    outcomes = collections.defaultdict(collections.Counter)
    lock = threading.Lock()
    halt = threading.Event()
    threads_n = 24  # some garbage is held open (the server waits for more): 1.5 s each

    def lane(i):
        rng = random.Random(seed * 17 + i)
        per_thread = rate / threads_n
        t0, n = time.monotonic(), 0
        while not halt.is_set():
            name, kind, make = cases[rng.randrange(len(cases))]
            connect = (lambda: unix_connect(socket_path, 1.5)) if kind == "grpc" else (lambda: tcp_connect(port, 1.5))
            got = raw_exchange(kind, connect, make(rng), timeout=1.5)
            if kind == "web" and got.startswith("HTTP ") and int(got[5:]) < 400:
                got = "accepted: " + got
            with lock:
                outcomes[name][got] += 1
            n += 1
            halt.wait(max(0.0, t0 + n / per_thread - time.monotonic()))

    while time.time() < start_at:
        time.sleep(0.01)
    t0 = time.monotonic()
    threads = [threading.Thread(target=lane, args=(i,), daemon=True) for i in range(threads_n)]
    for t in threads:
        t.start()
    halt.wait(seconds)
    active = time.monotonic() - t0
    halt.set()
    for t in threads:
        t.join(10)
    out.put({"lane": "raw", "active_seconds": active, "seconds": time.monotonic() - t0, "codes": {k: dict(v) for k, v in outcomes.items()},
             "examples": {}})


class Probe(threading.Thread):
    """Well-behaved clients every 0.5 s: whether, and how fast, each is served."""

    def __init__(self, rig, cookie):
        super().__init__(daemon=True)
        self.halt = threading.Event()
        alice = rig.hc.Client(rig.target, token=rig.tokens["alice"], timeout=5)
        bob = rig.hc.Client(rig.target, token=rig.tokens["bob"], timeout=5)
        self.clients = [alice, bob]
        self.rig = rig

        def web_status():
            status, _, _ = http_request(rig.port, "GET", "/api/status", headers={"Cookie": cookie}, timeout=5)
            if status != 200:
                raise RuntimeError(f"/api/status: {status}")
        self.calls = {"GetStatus (viewer)": alice.status,
                      "GetPreview (viewer)": lambda: alice.preview(0, decode=False),
                      "GetRig (operator)": bob.rig,
                      "web /api/status": web_status}
        self.times = collections.defaultdict(list)
        self.failures = collections.defaultdict(list)

    def run(self):
        while not self.halt.wait(0.5):
            for name, call in self.calls.items():
                t0 = time.monotonic()
                try:
                    call()
                    self.times[name].append(time.monotonic() - t0)
                except Exception as e:  # noqa: BLE001
                    self.failures[name].append(str(e)[:160])

    def stop(self):
        self.halt.set()
        self.join(30)
        for c in self.clients:
            c.close()
        out = {}
        for name in self.calls:
            t = sorted(self.times[name]) or [float("nan")]
            out[name] = {"served": len(self.times[name]), "failed": len(self.failures[name]),
                         "ms_p50": 1000 * t[len(t) // 2], "ms_max": 1000 * t[-1],
                         "failures": self.failures[name][:3]}
        return out


def echo_check(rig):
    """The server's own answer to each case that sends a 10 kB value with control characters, read
    once with a 1 MB metadata limit: gRPC's client refuses metadata over 8 kB by default and turns
    a longer message into RESOURCE_EXHAUSTED. {case: {code, length, control_characters, message}}."""
    grpc = rig.grpc
    ch = grpc.insecure_channel(rig.target, options=[("grpc.max_metadata_size", 1 << 20)])
    out = {}
    for name, service, method, req, md, _, _ in grpc_cases(grpc, rig.tokens, random.Random(0)):
        if "10 kB" not in name:
            continue
        call = ch.unary_unary(f"/{service}/{method}", request_serializer=lambda b: b,
                              response_deserializer=lambda b: b)
        try:
            call(req.SerializeToString(), timeout=5, metadata=md)
            out[name] = {"code": "OK", "length": 0, "control_characters": False, "message": ""}
        except grpc.RpcError as e:
            d = e.details() or ""
            out[name] = {"code": e.code().name, "length": len(d), "control_characters": not printable(d),
                         "message": d[:100]}
    ch.close()
    return out


def phase_bad_calls(rig, a, checks, cookies):
    log(f"phase 3: echo check, then {a.bad_rate} bad calls/s for {a.bad_seconds:.0f} s")
    echoes = echo_check(rig)
    ctx = multiprocessing.get_context("spawn")
    out = ctx.Queue()
    start_at = time.time() + 4  # the processes import gRPC first
    grpc_procs = 3
    shares = {"grpc": 0.80, "web": 0.15, "raw": 0.05}
    procs = []
    for i in range(grpc_procs):
        procs.append(ctx.Process(target=grpc_flood_process, daemon=True, args=(
            rig.progs["stubs"], rig.target, rig.tokens, a.bad_rate * shares["grpc"] / grpc_procs, a.bad_seconds,
            start_at, a.seed * 10 + i, out)))
    procs.append(ctx.Process(target=web_flood_process, daemon=True, args=(
        rig.port, cookies, a.bad_rate * shares["web"], a.bad_seconds, start_at, a.seed * 10 + 5, out)))
    procs.append(ctx.Process(target=raw_flood_process, daemon=True, args=(
        rig.d.socket, rig.port, rig.tokens, cookies["alice"][0], a.bad_rate * shares["raw"], a.bad_seconds,
        start_at, a.seed * 10 + 6, out)))
    for p in procs:
        p.start()
    while time.time() < start_at:
        time.sleep(0.05)
    probe = Probe(rig, cookies["carol"][0])
    with Window(rig, [p.pid for p in procs]) as w:
        probe.start()
        results = []
        for _ in procs:
            try:
                results.append(out.get(timeout=a.bad_seconds + 120))
            except Exception:
                break
    probes = probe.stop()
    for p in procs:
        p.join(10)
        if p.is_alive():
            p.terminate()
    lanes = {}
    cases = {}
    codes = collections.Counter()
    problems = collections.Counter()
    examples = {}
    for r in results:
        lane = lanes.setdefault(r["lane"], {"calls": 0, "seconds": 0.0, "processes": 0})
        lane["seconds"] = max(lane["seconds"], r["active_seconds"])
        lane["processes"] += 1
        if "stalled" in r:
            lane["stalled"] = lane.get("stalled", 0) + r["stalled"]
        for name, got in r["codes"].items():
            case = cases.setdefault(name, collections.Counter())
            for code, n in got.items():
                if code == "problem: " + OVER_LIMIT:  # which of the two, from the server's own answer
                    own = echoes.get(name, {}).get("length", 0) > 8000
                    code = "problem: " + (OWN_OVER_LIMIT if own else COLLATERAL)
                case[code] += n
                if code.startswith("problem: "):
                    problems[code[9:]] += n
                else:
                    lane["calls"] += n
                    codes[f"{r['lane']} {code}"] += n
        for name, ex in r["examples"].items():
            examples.setdefault(name, ex)
    total = sum(lane["calls"] for lane in lanes.values())
    seconds = max([lane["seconds"] for lane in lanes.values()] or [a.bad_seconds])  # while the lanes issued
    for lane in lanes.values():
        lane["per_s"] = lane["calls"] / max(lane["seconds"], 1e-9)
    accepted = problems.get("accepted", 0)
    unclear = sum(n for p, n in problems.items() if p != "accepted")
    r = {"seconds": a.bad_seconds, "issuing_seconds": seconds, "target_per_s": a.bad_rate,
         "achieved_per_s": total / max(seconds, 1e-9),
         "calls": total, "lanes": lanes, "codes": dict(codes), "problems": dict(problems),
         "problem_examples": examples, "cases": {k: dict(v) for k, v in cases.items()},
         "echo_check": echoes, "probes": probes, "daemon": w.result, "sets": w.result["sets"]}
    checks.add("phase3.no_set_lost", w.result["sets"]["sets_lost"] == 0, str(w.result["sets"]))
    checks.add("phase3.daemon_up", rig.alive())
    checks.add("phase3.every_lane_ran", len(results) == len(procs), f"{len(results)} of {len(procs)} reported")
    checks.add("phase3.nothing_accepted", accepted == 0,
               "; ".join(f"{k} ({got['problem: accepted']}): {examples.get(k)}" for k, got in cases.items()
                         if got.get("problem: accepted")))
    by_problem = collections.defaultdict(list)  # problem -> [(case, example)]
    for name, got in cases.items():
        for key in got:
            if key.startswith("problem: ") and key != "problem: accepted":
                by_problem[key[9:]].append((name, got[key]))
    r["problem_cases"] = {k: dict(v) for k, v in by_problem.items()}
    detail = []
    for problem, items in by_problem.items():
        items.sort(key=lambda kv: -kv[1])
        shown = ", ".join(f"{name} ({n})" for name, n in items[:4]) + (f", +{len(items) - 4} more cases"
                                                                        if len(items) > 4 else "")
        detail.append(f"{problem}: {sum(n for _, n in items)} calls: {shown}; e.g. {examples.get(items[0][0], '')}")
    checks.add("phase3.every_error_clear", unclear == 0, " | ".join(detail))
    long_echo = {k: e for k, e in echoes.items() if e["length"] > CLEAR_MESSAGE_CHARS or e["control_characters"]}
    checks.add("phase3.errors_echo_at_most_64_bytes", not long_echo,
               "; ".join(f"{k}: {e['code']}, {e['length']} chars"
                         f"{', control characters' if e['control_characters'] else ''}" for k, e in long_echo.items()))
    unserved = {k: v for k, v in probes.items() if v["failed"]}
    checks.add("phase3.other_clients_served", not unserved,
               "; ".join(f"{k}: {v['failed']} failed ({v['failures'][:1]})" for k, v in unserved.items()))
    raw_accepted = sum(n for name, got in cases.items() for k, n in got.items() if k.startswith("accepted"))
    checks.add("phase3.garbage_bytes_refused", raw_accepted == 0, f"{raw_accepted} garbage requests answered < 400")
    return r
