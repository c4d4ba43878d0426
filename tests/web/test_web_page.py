"""handscand's web page (daemon/web, docs/web.md), tried as its users and its attackers would.

WebSecurity: a real handscand on synthetic sim cameras, plain HTTP requests: no cookie is a 401
on every data URL, a viewer's POST to a control URL a 403, a POST without the CSRF token a 403
(what a cross-site form would send), a non-loopback address without TLS refused at start, the
sign-in slowed after 5 wrong tokens.

WebPageInBrowser: handscand on the sim rig (39 cameras of a rendered clip, 30 Hz, recording),
the page in headless Chromium driven by Selenium: a viewer signs in, the numbers on the page are
`handscanctl status --json`'s within one refresh, 39 thumbnails show images that change, a camera
that goes lost mid-session turns FAIL within 2 s and back, a viewer has no controls and an
operator's stop and start work, the console has no errors; it saves a screenshot
($HANDSCAN_WEB_SCREENSHOT). Skips where Chromium, ChromeDriver or Selenium are missing.

Run by ctest (tests/CMakeLists.txt) with HANDSCAND, HANDSCANCTL, HANDSCAN and MAKE_CREDENTIALS set.
"""
import http.client
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import unittest
import urllib.parse

HANDSCAND = os.environ.get("HANDSCAND", "")
HANDSCANCTL = os.environ.get("HANDSCANCTL", "")
HANDSCAN = os.environ.get("HANDSCAN", "")
MAKE_CREDENTIALS = os.environ.get("MAKE_CREDENTIALS", "")
RATE = 30
LOST_CAMERA = 5
# Triggers: seconds 30 to 34 of the session. The tests before test_4 (the browser's start, the
# sign-in, the thumbnails, the 3-D view) must be done by then: about 15 s here, so that a slower
# machine, or this one busy compiling beside the serial tests, has 15 s to spare.
LOST_FROM, LOST_UNTIL = 30 * RATE, 34 * RATE


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_credentials(folder):
    subprocess.run([MAKE_CREDENTIALS, "--out", folder, "--token", "alice:viewer",
                    "--token", "bob:operator"], check=True, capture_output=True)
    tokens = {}
    for name in ("alice", "bob"):
        with open(os.path.join(folder, "tokens.d", name + ".token")) as f:
            tokens[name] = f.read().split()[0]
    return os.path.join(folder, "tokens"), tokens


class Daemon:
    """handscand with the web page on 127.0.0.1:<free port>, until stop()."""

    def __init__(self, folder, cameras_yaml, tokens_file, sim_yaml):
        self.folder = folder
        self.port = free_port()
        self.socket = os.path.join(folder, "d.sock")
        config = os.path.join(folder, "d.yaml")
        with open(config, "w") as f:
            f.write(f"storage: {{root: {folder}/data}}\n{sim_yaml}\n"
                    f"service: {{listen: 'unix:{self.socket}', tokens: {tokens_file}, "
                    f"web: '127.0.0.1:{self.port}'}}\ncameras:\n{cameras_yaml}")
        self.err = open(os.path.join(folder, "d.err"), "w+")
        self.proc = subprocess.Popen([HANDSCAND, "--config", config], stdout=subprocess.DEVNULL,
                                     stderr=self.err)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError("handscand ended: " + self.log())
            if "web page on" in self.log():
                return
            time.sleep(0.05)
        raise RuntimeError("handscand did not serve its page: " + self.log())

    def log(self):
        self.err.flush()
        with open(self.err.name) as f:
            return f.read()

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.err.close()

    def request(self, method, path, body=None, headers=None):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=10)
        c.request(method, path, body=body, headers=headers or {})
        r = c.getresponse()
        data = r.read()
        c.close()
        return r, data

    def sign_in(self, token):
        r, _ = self.request("POST", "/login", urllib.parse.urlencode({"token": token}),
                            {"Content-Type": "application/x-www-form-urlencoded"})
        if r.status != 303:
            return None
        cookie = r.getheader("Set-Cookie").split(";")[0]
        r, data = self.request("GET", "/api/me", headers={"Cookie": cookie})
        return cookie, json.loads(data)["csrf"]

    def ctl(self, token_file, *args):
        out = subprocess.run([HANDSCANCTL, "--target", "unix:" + self.socket, "--token-file",
                              token_file, *args], capture_output=True, text=True, timeout=60)
        if out.returncode != 0:
            raise AssertionError(f"handscanctl {' '.join(args)}: {out.returncode} {out.stderr}")
        return out.stdout


def synthetic_cameras(n, width=64, height=48):
    return "".join(f"  - {{name: cam_{i:02d}, width: {width}, height: {height}}}\n" for i in range(n))


@unittest.skipUnless(HANDSCAND and MAKE_CREDENTIALS, "HANDSCAND and MAKE_CREDENTIALS not set")
class WebSecurity(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="handscan-web-")
        cls.tokens_file, cls.tokens = make_credentials(os.path.join(cls.tmp, "cred"))
        cls.daemon = Daemon(cls.tmp, synthetic_cameras(2), cls.tokens_file, "sim: {width: 64, height: 48}")

    @classmethod
    def tearDownClass(cls):
        cls.daemon.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_without_a_cookie_every_data_url_is_401_and_the_page_sends_to_sign_in(self):
        for path in ("/api/me", "/api/status", "/api/events", "/api/sessions", "/api/thumb/0",
                     "/api/camera/0", "/api/rig", "/api/mesh", "/api/ratetest"):
            r, _ = self.daemon.request("GET", path)
            self.assertEqual(r.status, 401, path)
        r, _ = self.daemon.request("GET", "/api/status", headers={"Cookie": "hs_session=" + "0" * 64})
        self.assertEqual(r.status, 401, "a made-up session id")
        r, _ = self.daemon.request("GET", "/")
        self.assertEqual((r.status, r.getheader("Location")), (303, "/login"))
        r, body = self.daemon.request("GET", "/login")
        self.assertEqual(r.status, 200)
        self.assertIn(b'name="token"', body)

    def raw(self, data, timeout=3):
        """Sends `data` on a new connection; returns what came back before it closed or
        `timeout` passed, and how long it took."""
        start = time.monotonic()
        with socket.create_connection(("127.0.0.1", self.daemon.port), timeout=timeout) as c:
            c.sendall(data)
            got = b""
            try:
                while True:
                    chunk = c.recv(65536)
                    if not chunk:
                        break
                    got += chunk
            except socket.timeout:
                pass
        return got, time.monotonic() - start

    def test_a_body_too_long_or_of_no_stated_length_is_refused_before_it_is_read(self):
        # Found by tests/load/misbehaving_clients.py: the body was read to its end before the
        # 413, so a client sending a byte a second held a server thread for as long as it liked.
        got, took = self.raw(b"POST /login HTTP/1.1\r\nHost: x\r\nContent-Length: 100000000000000\r\n"
                             b"Content-Type: application/x-www-form-urlencoded\r\n\r\nt")
        self.assertTrue(got.startswith(b"HTTP/1.1 413"), got[:80])
        self.assertLess(took, 2.5, "the connection was not closed at once")
        got, _ = self.raw(b"POST /api/control/stop HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n1\r\n")
        self.assertTrue(got.startswith(b"HTTP/1.1 411"), got[:80])

    def test_connections_that_say_nothing_do_not_lock_the_page_out(self):
        # Found by tests/load/misbehaving_clients.py: 64 idle connections filled the page's
        # threads until their keep-alive ran out.
        idle = [socket.create_connection(("127.0.0.1", self.daemon.port)) for _ in range(100)]
        try:
            start = time.monotonic()
            r, _ = self.daemon.request("GET", "/login")
            self.assertEqual(r.status, 200)
            self.assertLess(time.monotonic() - start, 1.5)
        finally:
            for c in idle:
                c.close()

    def test_the_last_rate_test_is_what_handscanctl_ratetest_ran(self):
        cookie, _ = self.daemon.sign_in(self.tokens["alice"])
        bob = os.path.join(self.tmp, "cred", "tokens.d", "bob.token")
        out = subprocess.run([HANDSCANCTL, "--target", "unix:" + self.daemon.socket, "--token-file", bob,
                              "--json", "ratetest", "--from", "10", "--to", "20", "--step", "10",
                              "--hold", "1", "--settle", "0", "--all"],
                             capture_output=True, text=True, timeout=120)
        self.assertIn(out.returncode, (0, 1), out.stderr)
        ran = json.loads(out.stdout)["steps"]
        r, body = self.daemon.request("GET", "/api/ratetest", headers={"Cookie": cookie})
        self.assertEqual(r.status, 200)
        shown = json.loads(body)["sessions"]
        self.assertEqual([s["name"] for s in shown], [s["session"] for s in ran])
        self.assertEqual([s["rate_hz"] for s in shown], [10, 20])
        for page_step, ctl_step in zip(shown, ran):
            self.assertEqual(int(page_step["triggers"]), ctl_step["triggers"], page_step["name"])
            self.assertEqual(int(page_step.get("complete", 0)), ctl_step["complete"], page_step["name"])
        # A later session that is not a rate test changes nothing on the page's plot.
        self.daemon.ctl(bob, "session", "start", "--name", "after", "--rate", "10", "--frames", "3")
        time.sleep(1)
        _, again = self.daemon.request("GET", "/api/ratetest", headers={"Cookie": cookie})
        self.assertEqual([s["name"] for s in json.loads(again)["sessions"]], [s["session"] for s in ran])

    def test_the_cookie_is_httponly_and_samesite_strict_and_the_token_goes_in_no_url(self):
        r, _ = self.daemon.request("POST", "/login", urllib.parse.urlencode({"token": self.tokens["alice"]}),
                                   {"Content-Type": "application/x-www-form-urlencoded"})
        self.assertEqual(r.status, 303)
        self.assertEqual(r.getheader("Location"), "/")
        cookie = r.getheader("Set-Cookie")
        self.assertIn("HttpOnly", cookie)
        self.assertIn("SameSite=Strict", cookie)
        self.assertNotIn(self.tokens["alice"], cookie)

    def test_a_wrong_token_is_refused_without_saying_more(self):
        r1, b1 = self.daemon.request("POST", "/login", "token=" + "ab" * 32,
                                     {"Content-Type": "application/x-www-form-urlencoded"})
        r2, b2 = self.daemon.request("POST", "/login", "token=alice",
                                     {"Content-Type": "application/x-www-form-urlencoded"})
        self.assertEqual((r1.status, r2.status), (401, 401))
        self.assertEqual(b1, b2)
        self.assertIsNone(r1.getheader("Set-Cookie"))

    def test_a_viewers_post_to_a_control_url_is_403_and_starts_nothing(self):
        cookie, csrf = self.daemon.sign_in(self.tokens["alice"])
        for path in ("/api/control/start", "/api/control/stop", "/api/control/rate",
                     "/api/control/trigger"):
            r, body = self.daemon.request("POST", path, json.dumps({"name": "v", "rate_hz": 5}),
                                          {"Cookie": cookie, "X-CSRF-Token": csrf,
                                           "Content-Type": "application/json"})
            self.assertEqual(r.status, 403, path)
            self.assertIn("viewer", json.loads(body)["error"])
        r, body = self.daemon.request("GET", "/api/status", headers={"Cookie": cookie})
        self.assertFalse(json.loads(body)["session_running"])

    def test_a_post_without_the_csrf_token_is_403_even_from_an_operator(self):
        cookie, csrf = self.daemon.sign_in(self.tokens["bob"])
        # What a form on another site would send with the operator's cookie (were it sent).
        form = {"Cookie": cookie, "Content-Type": "application/x-www-form-urlencoded",
                "Origin": "http://evil.example"}
        r, _ = self.daemon.request("POST", "/api/control/start", "name=x&rate_hz=5", form)
        self.assertEqual(r.status, 403)
        r, _ = self.daemon.request("POST", "/api/control/start", json.dumps({"name": "x"}),
                                   {"Cookie": cookie, "X-CSRF-Token": "0" * 64})
        self.assertEqual(r.status, 403, "a wrong CSRF token")
        r, _ = self.daemon.request("POST", "/logout", "", {"Cookie": cookie})
        self.assertEqual(r.status, 403, "sign-out without the CSRF token")
        r, body = self.daemon.request("GET", "/api/status", headers={"Cookie": cookie})
        self.assertFalse(json.loads(body)["session_running"])
        # The same request with the token starts and stops a session: the 403s are not blanket.
        ok = {"Cookie": cookie, "X-CSRF-Token": csrf, "Content-Type": "application/json"}
        r, body = self.daemon.request("POST", "/api/control/start",
                                      json.dumps({"name": "csrf-ok", "rate_hz": 5, "record_frames": False}), ok)
        self.assertEqual(r.status, 200, body)
        self.assertEqual(json.loads(body)["started_by"], "bob")
        r, body = self.daemon.request("POST", "/api/control/start", json.dumps({"name": 7}), ok)
        self.assertEqual(r.status, 400)
        self.assertIn("name: expected a string", json.loads(body)["error"])
        r, body = self.daemon.request("POST", "/api/control/stop", "{}", ok)
        self.assertEqual(r.status, 200, body)

    def test_hostile_requests_get_clear_errors_and_change_nothing(self):
        cookie, csrf = self.daemon.sign_in(self.tokens["bob"])
        ok = {"Cookie": cookie, "X-CSRF-Token": csrf, "Content-Type": "application/json"}
        cases = [
            ("/api/control/start", "not json", 400, "body: expected a JSON object"),
            ("/api/control/start", "[1, 2]", 400, "body: expected a JSON object"),
            ("/api/control/start", json.dumps({"name": "x", "rate_hz": "fast"}), 400,
             "rate_hz: expected a number"),
            ("/api/control/start", json.dumps({"name": "x", "rate_hz": 1e308}), 400, "rate_hz"),
            ("/api/control/start", json.dumps({"name": "a\u0001b", "rate_hz": 5}), 400, "name"),
            ("/api/control/start", json.dumps({"name": "x" * 5000, "rate_hz": 5}), 400, "name"),
            ("/api/control/start", json.dumps({"name": "x", "record_frames": "yes"}), 400,
             "record_frames: expected true or false"),
            ("/api/control/trigger", json.dumps({"count": -3}), 400, "count"),
            ("/api/control/trigger", json.dumps({"count": 1e9}), 400, "count"),
            ("/api/control/rate", json.dumps({"rate_hz": -1}), None, "rate_hz"),
        ]
        for path, body, status, words in cases:
            r, data = self.daemon.request("POST", path, body, ok)
            if status:
                self.assertEqual(r.status, status, (path, body[:60], data))
            else:
                self.assertGreaterEqual(r.status, 400, (path, body[:60], data))
            self.assertIn(words, json.loads(data)["error"], (path, body[:60]))
        r, _ = self.daemon.request("POST", "/api/control/start", "{" * 200000, ok)
        self.assertEqual(r.status, 413, "a body over 64 KiB")
        r, _ = self.daemon.request("POST", "/api/control/start", "[" * 60000, ok)
        self.assertEqual(r.status, 400, "deeply nested JSON")
        for path in ("/api/thumb/99", "/api/thumb/-1", "/api/thumb/99999999999", "/api/camera/2",
                     "/nothing", "/api/thumb/0%00"):
            r, _ = self.daemon.request("GET", path, headers={"Cookie": cookie})
            self.assertIn(r.status, (404, 503), path)
        r, body = self.daemon.request("GET", "/api/status", headers={"Cookie": cookie})
        self.assertEqual(r.status, 200)
        self.assertFalse(json.loads(body)["session_running"])
        self.assertIsNone(self.daemon.proc.poll())

    def test_streams_beyond_the_limit_are_refused_and_one_that_never_reads_costs_nothing(self):
        cookie, _ = self.daemon.sign_in(self.tokens["alice"])
        streams = []
        refused = 0
        for _ in range(52):
            s = socket.create_connection(("127.0.0.1", self.daemon.port))
            s.sendall(f"GET /api/events HTTP/1.1\r\nHost: x\r\nCookie: {cookie}\r\n\r\n".encode())
            streams.append(s)
        for s in streams:
            s.settimeout(5)
            head = s.recv(256)
            refused += b" 503 " in head
        # 48 streams served, the rest refused; none of them reads from now on.
        self.assertEqual(refused, 52 - 48)
        time.sleep(3)
        r, body = self.daemon.request("GET", "/api/status", headers={"Cookie": cookie})
        self.assertEqual(r.status, 200, "the page still answers while 48 streams are not read")
        for s in streams:
            s.close()
        # Their threads come back: a new stream is served within a few seconds.
        deadline = time.monotonic() + 10
        while True:
            s = socket.create_connection(("127.0.0.1", self.daemon.port))
            s.settimeout(5)
            s.sendall(f"GET /api/events HTTP/1.1\r\nHost: x\r\nCookie: {cookie}\r\n\r\n".encode())
            head = s.recv(256)
            s.close()
            if b" 200 " in head:
                break
            self.assertLess(time.monotonic(), deadline, head)
            time.sleep(0.5)

    def test_under_tls_the_page_is_https_and_the_cookie_secure(self):
        import ssl
        folder = tempfile.mkdtemp(prefix="tls-", dir=self.tmp)
        cred = os.path.join(self.tmp, "cred")
        port = free_port()
        config = os.path.join(folder, "d.yaml")
        with open(config, "w") as f:
            f.write(f"storage: {{root: {folder}/data}}\nsim: {{width: 64, height: 48}}\n"
                    f"service: {{listen: 'unix:{folder}/d.sock', tokens: {self.tokens_file}, "
                    f"tls: {{cert: {cred}/server.crt, key: {cred}/server.key}}}}\n"
                    f"cameras:\n{synthetic_cameras(1)}")
        err = open(os.path.join(folder, "d.err"), "w+")
        proc = subprocess.Popen([HANDSCAND, "--config", config, "--web", f"127.0.0.1:{port}"],
                                stdout=subprocess.DEVNULL, stderr=err)
        try:
            deadline = time.monotonic() + 20
            while "web page on https://" not in open(err.name).read():
                self.assertIsNone(proc.poll(), open(err.name).read())
                self.assertLess(time.monotonic(), deadline, open(err.name).read())
                time.sleep(0.05)
            ctx = ssl.create_default_context(cafile=os.path.join(cred, "ca.crt"))
            c = http.client.HTTPSConnection("127.0.0.1", port, timeout=10, context=ctx)
            c.request("POST", "/login", urllib.parse.urlencode({"token": self.tokens["alice"]}),
                      {"Content-Type": "application/x-www-form-urlencoded"})
            r = c.getresponse()
            r.read()
            self.assertEqual(r.status, 303)
            self.assertIn("; Secure", r.getheader("Set-Cookie"))
            c.close()
            plain = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
            with self.assertRaises((http.client.HTTPException, OSError)):
                plain.request("GET", "/api/status")
                plain.getresponse().read()
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(30)
            err.close()

    def test_a_non_loopback_address_without_tls_is_refused_at_start(self):
        config = os.path.join(self.tmp, "open.yaml")
        with open(config, "w") as f:
            f.write(f"storage: {{root: {self.tmp}/data2}}\nsim: {{width: 64, height: 48}}\n"
                    f"service: {{listen: 'unix:{self.tmp}/open.sock'}}\ncameras:\n{synthetic_cameras(1)}")
        for address in ("0.0.0.0:0", "192.0.2.7:8080"):
            p = subprocess.run([HANDSCAND, "--config", config, "--web", address], capture_output=True,
                               text=True, timeout=30)
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn("service.web: " + address + " is not a loopback address", p.stderr)
            self.assertIn("service.tls", p.stderr)

    def test_sign_in_is_slowed_after_5_wrong_tokens(self):
        # Its own daemon: the brake is per address, and every test here comes from 127.0.0.1.
        folder = tempfile.mkdtemp(prefix="brake-", dir=self.tmp)
        d = Daemon(folder, synthetic_cameras(1), self.tokens_file, "sim: {width: 64, height: 48}")
        try:
            times = []
            for _ in range(6):
                t = time.monotonic()
                r, _ = d.request("POST", "/login", "token=" + "cd" * 32,
                                 {"Content-Type": "application/x-www-form-urlencoded"})
                times.append(time.monotonic() - t)
                self.assertEqual(r.status, 401)
            self.assertLess(max(times[:5]), 1.0, times)
            self.assertGreaterEqual(times[5], 1.9, times)
            # The right token still works, after the same wait.
            t = time.monotonic()
            self.assertIsNotNone(d.sign_in(self.tokens["bob"]))
            self.assertGreaterEqual(time.monotonic() - t, 1.9)
        finally:
            d.stop()


def browser_missing():
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "python3-selenium is not installed"
    for p in ("/usr/bin/chromium", "/usr/bin/chromedriver"):
        if not os.path.exists(p):
            return p + " is not installed (Debian's chromium and chromium-driver)"
    return ""


@unittest.skipUnless(HANDSCAND and HANDSCANCTL and HANDSCAN and MAKE_CREDENTIALS, "programs not set")
@unittest.skipIf(browser_missing(), browser_missing())
class WebPageInBrowser(unittest.TestCase):
    """One session watched through the page; the tests run in their name's order."""

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="handscan-page-")
        cls.tokens_file, cls.tokens = make_credentials(os.path.join(cls.tmp, "cred"))
        cls.token_files = {n: os.path.join(cls.tmp, "cred", "tokens.d", n + ".token") for n in cls.tokens}
        clip = os.path.join(cls.tmp, "clip")
        subprocess.run([HANDSCAN, "sim", "generate", "--preset", "ideal", "--out", clip, "--poses", "4", "--width", "320",
                        "--height", "240", "--detail", "1"], check=True, capture_output=True, timeout=300)
        cams = ""
        for i in range(39):
            fault = (f", faults: {{lost_from: {LOST_FROM}, lost_until: {LOST_UNTIL}}}"
                     if i == LOST_CAMERA else "")
            cams += f"  - {{name: cam_{i:02d}, width: 320, height: 240{fault}}}\n"
        cls.daemon = Daemon(cls.tmp, cams, cls.tokens_file,
                            f"sim: {{clip: {clip}, poses: 4}}\ncalibration: {clip}/rig.yaml\n"
                            f"hand_model: {clip}/hand.yaml")
        try:
            cls.daemon.ctl(cls.token_files["bob"], "session", "start", "--name", "watched", "--rate",
                           str(RATE), "--raw", "--codec", "lz4", "--stages", "frame-stats,markers")
            cls.browser = cls.start_browser()
        except BaseException:
            # tearDownClass does not run when setUpClass fails: nothing may be left running.
            cls.daemon.stop()
            shutil.rmtree(cls.tmp, ignore_errors=True)
            raise
        cls.url = f"http://127.0.0.1:{cls.daemon.port}"

    @staticmethod
    def start_browser():
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        options = webdriver.ChromeOptions()
        options.binary_location = "/usr/bin/chromium"
        # No GPU here: WebGL runs on SwiftShader, which Chromium wants opted into.
        for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1600,1100",
                  "--enable-unsafe-swiftshader"):
            options.add_argument(a)
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        browser = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
        browser.set_page_load_timeout(30)
        return browser

    @classmethod
    def tearDownClass(cls):
        cls.browser.quit()
        cls.daemon.stop()
        shutil.rmtree(cls.tmp, ignore_errors=True)

    # Helpers.
    def js(self, script, *args):
        return self.browser.execute_script(script, *args)

    def wait(self, what, condition, timeout=10):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            v = condition()
            if v:
                return v
            time.sleep(0.05)
        self.fail(f"{what}: not within {timeout} s")

    def sign_in(self, name):
        from selenium.webdriver.common.by import By
        self.browser.get(self.url + "/")
        self.wait("the sign-in page", lambda: self.browser.current_url.endswith("/login"))
        self.browser.find_element(By.ID, "token").send_keys(self.tokens[name])
        self.browser.find_element(By.ID, "signin").click()
        self.wait("statuses on the page", lambda: int(self.js("return document.body.dataset.statusCount || 0")) >= 3)

    def text(self, element_id):
        return self.js("const e = document.getElementById(arguments[0]); return e ? e.textContent.trim() : null;",
                       element_id)

    def status(self):
        return json.loads(self.daemon.ctl(self.token_files["alice"], "--json", "status"))

    # The tests, in order.
    def test_1_a_viewer_signs_in_and_sees_no_controls(self):
        self.sign_in("alice")
        self.assertIsNone(self.js("return document.getElementById('controls')"))
        self.assertIn("alice", self.text("who"))
        self.assertEqual(self.js("return document.querySelectorAll('#cameras .camera').length"), 39)

    def test_2_the_numbers_are_handscanctls_within_one_refresh(self):
        for _ in range(3):
            before = self.status()
            page = {k: self.text(k) for k in ("triggers", "complete", "partial", "recorded",
                                               "store-dropped", "session-name", "drop-camera")}
            page_ns = int(self.js("return document.body.dataset.statusTime"))
            after = self.status()
            s0, s1 = before["session"], after["session"]
            self.assertEqual(page["session-name"], s1["name"])
            self.assertEqual(self.text("daemon"), "handscand " + after["daemon_version"])
            # Counters are monotonic: the page's lies between the two handscanctl reads, give or
            # take one refresh (200 ms: 6 triggers at 30 Hz) on either side.
            slack = RATE // 5 + 2
            for key, field in (("triggers", "triggers"), ("complete", "complete"),
                               ("recorded", "recorded")):
                v = int(page[key])
                self.assertGreaterEqual(v, int(s0[field]) - slack, key)
                self.assertLessEqual(v, int(s1[field]) + slack, key)
            self.assertEqual(int(page["partial"]), int(s1["partial"]))
            self.assertEqual(int(page["store-dropped"]), int(s1["store_dropped"]))
            # The page's Status is at most one refresh (and the reads' time) older than handscanctl's.
            self.assertLess(abs(int(after["time_unix_ns"]) - page_ns) / 1e9, 1.0)
            time.sleep(0.5)

    def test_3_thirty_nine_thumbnails_show_images_that_change(self):
        shot = """return Array.from(document.querySelectorAll('#cameras img.thumb')).map(img => {
                    if (!img.complete || !img.naturalWidth) return null;
                    const w = img.naturalWidth, h = img.naturalHeight;
                    const c = document.createElement('canvas'); c.width = w; c.height = h;
                    const g = c.getContext('2d'); g.drawImage(img, 0, 0);
                    const d = g.getImageData(0, 0, w, h).data; let hash = 0;
                    for (let i = 0; i < d.length; ++i) hash = (hash * 31 + d[i]) | 0;
                    return w + 'x' + h + ':' + hash; });"""
        first = self.wait("39 thumbnails loaded", lambda: (lambda v: v if all(v) and len(v) == 39 else None)(self.js(shot)))
        # The cameras serve the clip's 4 poses in turn, one per trigger, and a thumbnail shows
        # whichever was served when it was encoded: two looks agree by chance one time in four.
        # Ten looks 0.6 s apart (2 Hz refresh) all agree with odds (1/4)^9 per camera.
        seen = [{v} for v in first]
        for _ in range(9):
            time.sleep(0.6)
            for i, v in enumerate(self.js(shot)):
                if v:
                    seen[i].add(v)
        still = [f"cam_{i:02d}" for i, s in enumerate(seen) if len(s) < 2]
        self.assertEqual(still, [], "thumbnails that never changed")

    def test_3b_the_3d_view_shows_the_markers_and_segments_of_recent_sets(self):
        box = "document.getElementById('view3d').dataset"
        self.wait("markers in the 3-D view", lambda: int(self.js(f"return {box}.markers || 0")) > 0)
        seq = int(self.js(f"return {box}.seq"))
        self.assertGreater(int(self.js(f"return {box}.segments || 0")), 0, "no segment solved")
        self.assertIsNotNone(self.js("return document.querySelector('#view3d canvas')"))
        self.wait("a newer set in the 3-D view", lambda: int(self.js(f"return {box}.seq")) > seq)
        if os.environ.get("HANDSCAN_WEB_SCREENSHOT"):  # the whole page, for docs/web-page.png
            size = self.browser.get_window_size()
            self.browser.set_window_size(1600, 2300)
            time.sleep(1.5)
            self.browser.save_screenshot(os.environ["HANDSCAN_WEB_SCREENSHOT"])
            self.browser.set_window_size(size["width"], size["height"])

    def test_3c_a_cameras_panel_shows_its_frame_counters_and_settings(self):
        from selenium.webdriver.common.by import By
        self.browser.find_element(By.CSS_SELECTOR, '#cameras .camera[data-index="7"]').click()
        self.wait("the panel open", lambda: self.js("return document.getElementById('camera-detail').classList.contains('open')"))
        self.assertEqual(self.text("camera-detail-title"), "cam_07")
        self.wait("its full frame", lambda: self.js("const i = document.getElementById('camera-detail-img'); return i.naturalWidth === 320 && i.naturalHeight === 240;"))
        size = self.wait("its settings", lambda: self.js(
            "const r = document.querySelector('#camera-detail-settings tr[data-key=\"size\"] td'); return r && r.textContent;"))
        self.assertEqual(size, "320 x 240")
        self.browser.find_element(By.ID, "camera-detail-close").click()
        self.wait("the panel closed", lambda: not self.js("return document.getElementById('camera-detail').classList.contains('open')"))

    def test_4_a_lost_camera_turns_fail_within_2_s_and_back(self):
        name = f"cam_{LOST_CAMERA:02d}"
        state = lambda: self.js("return document.querySelector('#cameras .camera[data-name=\"' + arguments[0] + '\"]').dataset.state", name)
        self.assertNotEqual(state(), "FAIL", "the tests before took longer than the %d s before "
                            "the camera's loss" % (LOST_FROM // RATE))
        # The camera is lost from trigger LOST_FROM on: the page's trigger count tells when.
        failed_at = self.wait("FAIL on the page", lambda: int(self.text("triggers")) if state() == "FAIL" else None, timeout=40)
        self.assertGreaterEqual(failed_at, LOST_FROM)
        self.assertLessEqual(failed_at, LOST_FROM + 2 * RATE, "FAIL more than 2 s after the loss")
        self.assertEqual(self.text("overall"), "FAIL")
        back_at = self.wait("back from FAIL", lambda: int(self.text("triggers")) if state() != "FAIL" else None, timeout=20)
        self.assertGreaterEqual(back_at, LOST_UNTIL)
        self.assertLessEqual(back_at, LOST_UNTIL + 2 * RATE, "back more than 2 s after the camera")

    def test_5_an_operators_stop_and_start_work(self):
        from selenium.webdriver.common.by import By
        # Off the page first (to the sign-in page, which has no script): the page's requests
        # without the cookie would be 401s in the console.
        self.browser.get(self.url + "/login")
        self.browser.delete_all_cookies()
        self.sign_in("bob")
        self.wait("the operator's controls", lambda: self.js("return document.getElementById('controls') !== null"))
        self.browser.find_element(By.ID, "stop-btn").click()
        self.wait("the session stopped", lambda: not self.status()["session_running"])
        self.wait("the page says finished", lambda: self.text("session-state") == "finished")
        box = self.browser.find_element(By.ID, "start-name")
        box.clear()
        box.send_keys("from-the-page")
        rate = self.browser.find_element(By.ID, "start-rate")
        rate.clear()
        rate.send_keys("10")
        record = self.browser.find_element(By.ID, "start-record")
        if record.is_selected():
            record.click()
        self.browser.find_element(By.ID, "start-btn").click()
        self.wait("the page's session running", lambda: self.status()["session_running"])
        s = self.status()["session"]
        self.assertEqual((s["name"], s["started_by"], s["rate_hz"]), ("from-the-page", "bob", 10))
        self.wait("the page shows it", lambda: self.text("session-name") == "from-the-page")
        self.browser.find_element(By.ID, "stop-btn").click()
        self.wait("stopped again", lambda: not self.status()["session_running"])

    def test_5b_the_last_rate_test_is_plotted(self):
        bob = os.path.join(self.tmp, "cred", "tokens.d", "bob.token")
        self.daemon.ctl(bob, "ratetest", "--from", "5", "--to", "10", "--step", "5", "--hold", "1",
                        "--settle", "0", "--all")
        # The page asks every 10 s.
        self.wait("two steps on the page", lambda: self.js("return document.body.dataset.ratetestSteps") == "2",
                  timeout=25)
        rows = self.js("return Array.from(document.querySelectorAll('#ratetest tbody tr'))"
                       ".map(r => r.cells[0].textContent)")
        self.assertEqual(rows, ["5.0", "10.0"])
        self.assertTrue(self.js("return document.getElementById('ratetest-note').hidden"))

    def test_6_the_console_has_no_errors(self):
        logs = self.browser.get_log("browser")
        # The GL driver's performance notes (the software WebGL of a machine without a GPU, when
        # the screenshot reads the 3-D view's pixels) are the browser's, not the page's.
        errors = [e for e in logs if e["level"] in ("SEVERE", "WARNING")
                  and not (e.get("source") == "rendering" and "GL Driver Message" in e["message"])]
        self.assertEqual(errors, [], "\n".join(e["message"] for e in errors))


if __name__ == "__main__":
    unittest.main(verbosity=2)
