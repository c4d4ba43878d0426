"""handscan.client: first against a small in-process gRPC server made from the generated
servicers (metadata, errors, streams, TLS; needs no daemon), then against handscand serving a
tiny simulated rig on a unix socket (`--listen`): a whole session, argument and state errors,
and examples/start_watch_stop.py end to end.

The tools come from the environment (ctest sets them): HANDSCAN, HANDSCAND and
HANDSCAN_SOURCE_DIR; the stubs from build/python on PYTHONPATH. A part skips, not fails, when
what it needs is missing (handscand without --listen skips the daemon tests).
HANDSCAN_KEEP_TMP=1 keeps the daemon's folder (clip, data, log)."""

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import unittest
from concurrent import futures

try:
    import numpy as np
    import grpc
    from handscan import client as hc
    from handscan.client import Client, RpcError
    from handscan.v1 import (control_pb2, control_pb2_grpc, monitor_pb2, monitor_pb2_grpc,
                             results_pb2, results_pb2_grpc, rig_pb2)
except ImportError as e:
    raise unittest.SkipTest("handscan.client cannot be imported: %s" % e)

import handscan

HANDSCAN = os.environ.get("HANDSCAN", "")
HANDSCAND = os.environ.get("HANDSCAND", "")
SOURCE = os.environ.get("HANDSCAN_SOURCE_DIR",
                        os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", "..")))
EXAMPLE = os.path.join(SOURCE, "clients", "python", "examples", "start_watch_stop.py")


def run(args, timeout=120, env=None):
    return subprocess.run(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          timeout=timeout, env=env)


# --- A fake daemon from the generated servicers ---------------------------------------------

class FakeControl(control_pb2_grpc.ControlServicer):
    def StartSession(self, request, context):
        if request.rate_hz < 0:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT,
                          "rate_hz: expected >= 0 (got %g)" % request.rate_hz)
        return rig_pb2.SessionInfo(name=request.name, rate_hz=request.rate_hz,
                                   codec=request.codec, stages=request.stages,
                                   metadata=request.metadata,
                                   state=rig_pb2.SESSION_STATE_RUNNING)

    def SetCameraSettings(self, request, context):
        # Echoes what was set: a field left out reads back as -1.
        r = control_pb2.SetCameraSettingsReply()
        for name in request.cameras or ["all"]:
            r.results.add(camera=name, ok=True,
                          exposure_us=request.exposure_us if request.HasField("exposure_us")
                          else -1,
                          gain_db=request.gain_db if request.HasField("gain_db") else -1)
        return r


class FakeMonitor(monitor_pb2_grpc.MonitorServicer):
    def GetStatus(self, request, context):
        md = dict(context.invocation_metadata())
        # The metadata the client sent, handed back in two string fields.
        return monitor_pb2.Status(control_holder=md.get("handscan-operator", ""),
                                  daemon_version=md.get("authorization", ""))


class FakeResults(results_pb2_grpc.ResultsServicer):
    def __init__(self):
        self.cancelled = threading.Event()
        self.requests = []

    def WatchResults(self, request, context):
        self.requests.append(request)
        context.add_callback(self.cancelled.set)
        seq = 0
        while context.is_active():
            r = results_pb2.FrameSetResult(seq=seq, outcome=results_pb2.OUTCOME_COMPLETE)
            r.markers.add(segment="W", index=0, x=1, y=2, z=3)
            yield r
            seq += 1
            time.sleep(0.02)

    def GetPreview(self, request, context):
        from PIL import Image
        import io
        b = io.BytesIO()
        Image.new("RGB", (32, 24), (200, 10, 10)).save(b, "JPEG")
        return results_pb2.Preview(camera=request.camera, width=32, height=24,
                                   jpeg=b.getvalue())


def fake_server(port_spec, credentials=None):
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=8))
    results = FakeResults()
    control_pb2_grpc.add_ControlServicer_to_server(FakeControl(), server)
    monitor_pb2_grpc.add_MonitorServicer_to_server(FakeMonitor(), server)
    results_pb2_grpc.add_ResultsServicer_to_server(results, server)
    port = (server.add_secure_port(port_spec, credentials) if credentials
            else server.add_insecure_port(port_spec))
    server.start()
    return server, results, port


def has_pil():
    try:
        import PIL.Image  # noqa: F401
        return True
    except ImportError:
        return False


class FakeServerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="handscan-py-client-")
        cls.target = "unix:" + os.path.join(cls.tmp, "fake.sock")
        cls.server, cls.results, _ = fake_server(cls.target)

    @classmethod
    def tearDownClass(cls):
        cls.server.stop(None)
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_operator_and_token_are_call_metadata(self):
        with Client(self.target, operator="ana@rig", token="s3cret") as c:
            s = c.status()
        self.assertEqual(s.control_holder, "ana@rig")
        self.assertEqual(s.daemon_version, "Bearer s3cret")

    def test_token_file_first_line_and_default_operator(self):
        path = os.path.join(self.tmp, "token")
        with open(path, "w") as f:
            f.write("tok-1\nsecond line\n")
        with Client(self.target, token_file=path) as c:
            s = c.status()
        self.assertEqual(s.daemon_version, "Bearer tok-1")
        self.assertTrue(s.control_holder.endswith("@" + socket.gethostname()), s.control_holder)

    def test_no_token_no_authorization(self):
        with Client(self.target) as c:
            self.assertEqual(c.status().daemon_version, "")

    def test_errors_are_rpc_errors_code_details(self):
        with Client(self.target) as c:
            with self.assertRaises(RpcError) as cm:
                c.start_session("x", rate_hz=-1)
        e = cm.exception
        self.assertIsInstance(e, grpc.RpcError)
        self.assertEqual(e.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertEqual(e.details(), "rate_hz: expected >= 0 (got -1)")
        self.assertEqual(str(e), "INVALID_ARGUMENT: rate_hz: expected >= 0 (got -1)")
        with Client(self.target) as c:
            with self.assertRaises(RpcError) as cm:
                c.rig()  # not implemented by the fake
        self.assertEqual(cm.exception.code(), grpc.StatusCode.UNIMPLEMENTED)

    def test_unreachable_daemon(self):
        with Client("unix:" + os.path.join(self.tmp, "none.sock"), timeout=2) as c:
            with self.assertRaises(RpcError) as cm:
                c.status()
        self.assertEqual(cm.exception.code(), grpc.StatusCode.UNAVAILABLE)
        self.assertTrue(str(cm.exception).startswith("UNAVAILABLE: "))

    def test_start_session_fields(self):
        with Client(self.target) as c:
            info = c.start_session("s", rate_hz=30, codec="lz4", stages=["markers"],
                                   metadata={"subject": "S01", "n": 3})
            self.assertEqual(info.codec, rig_pb2.CODEC_LZ4)
            self.assertEqual(list(info.stages), ["markers"])
            self.assertEqual(dict(info.metadata), {"subject": "S01", "n": "3"})
            with self.assertRaises(ValueError):
                c.start_session("s", projector="sometimes")

    def test_camera_settings_only_the_fields_given(self):
        with Client(self.target) as c:
            r = c.set_camera_settings("cam_03", exposure_us=2500)
        self.assertEqual(len(r.results), 1)
        self.assertEqual(r.results[0].camera, "cam_03")
        self.assertEqual(r.results[0].exposure_us, 2500)
        self.assertEqual(r.results[0].gain_db, -1)

    def test_stream_stops_with_break_cancel_with_and_seconds(self):
        with Client(self.target) as c:
            # cancel() from another thread ends a blocked iteration without an error.
            self.results.cancelled.clear()
            s = c.watch_results(components=["markers", "segments"], every=2)
            threading.Timer(0.3, s.cancel).start()
            got = [r.seq for r in s]
            self.assertGreater(len(got), 2)
            self.assertEqual(got, list(range(len(got))))
            self.assertTrue(self.results.cancelled.wait(5), "the server saw the cancel")
            req = self.results.requests[-1]
            self.assertEqual(list(req.components), [results_pb2.COMPONENT_MARKERS,
                                                    results_pb2.COMPONENT_SEGMENTS])
            self.assertEqual(req.every, 2)
            # A with block cancels on leaving.
            self.results.cancelled.clear()
            with c.watch_results() as s:
                for r in s:
                    if r.seq == 3:
                        break
            self.assertTrue(self.results.cancelled.wait(5))
            # seconds: the stream ends by itself.
            t0 = time.monotonic()
            n = sum(1 for _ in c.watch_results(seconds=0.5))
            self.assertGreater(n, 2)
            self.assertLess(time.monotonic() - t0, 3)

    @unittest.skipUnless(has_pil(), "Pillow missing (Debian: python3-pil)")
    def test_preview_decodes_with_pil(self):
        with Client(self.target) as c:
            img = c.preview(3)
            self.assertEqual(img.shape, (24, 32, 3))
            self.assertGreater(int(img[..., 0].mean()), 150)
            self.assertEqual(c.preview("cam_03", decode=False)[:2], b"\xff\xd8")

    @unittest.skipUnless(shutil.which("openssl"), "openssl missing")
    def test_tls_with_ca_client_cert_and_server_name(self):
        d = tempfile.mkdtemp(prefix="handscan-py-tls-", dir=self.tmp)

        def cert(name, *extra):
            r = run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2",
                     "-subj", "/CN=" + name, "-keyout", os.path.join(d, name + ".key"),
                     "-out", os.path.join(d, name + ".pem")] + list(extra))
            self.assertEqual(r.returncode, 0, r.stderr)
            return [hc._read(os.path.join(d, name + ext)) for ext in (".key", ".pem")]

        skey, spem = cert("handscand", "-addext", "subjectAltName=DNS:handscand")
        cert("operator")
        creds = grpc.ssl_server_credentials(
            [(skey, spem)], root_certificates=hc._read(os.path.join(d, "operator.pem")),
            require_client_auth=True)
        server, _, port = fake_server("127.0.0.1:0", creds)
        try:
            with Client("127.0.0.1:%d" % port, ca=os.path.join(d, "handscand.pem"),
                        cert=os.path.join(d, "operator.pem"),
                        key=os.path.join(d, "operator.key"), server_name="handscand",
                        operator="tls@rig", token="t") as c:
                s = c.status()
                self.assertEqual((s.control_holder, s.daemon_version), ("tls@rig", "Bearer t"))
            # Without the client certificate the daemon refuses the connection.
            with Client("127.0.0.1:%d" % port, ca=os.path.join(d, "handscand.pem"),
                        server_name="handscand", timeout=3) as c:
                with self.assertRaises(RpcError) as cm:
                    c.status()
                self.assertEqual(cm.exception.code(), grpc.StatusCode.UNAVAILABLE)
        finally:
            server.stop(None)

    def test_client_arguments(self):
        with self.assertRaises(ValueError):
            Client(self.target, ca="/nonexistent/ca.pem")  # TLS options on a unix socket
        with self.assertRaises(ValueError):
            Client("localhost:1", cert="c.pem")  # cert without key
        self.assertEqual(Client("/run/x.sock").target, "unix:/run/x.sock")


class NumpyHelpersTest(unittest.TestCase):
    def test_markers_array(self):
        r = results_pb2.FrameSetResult()
        r.markers.add(segment="P1", index=1, x=1.5, y=2, z=3)
        r.markers.add(x=4, y=5, z=6)
        xyz, names = hc.markers_array(r)
        self.assertEqual(xyz.dtype, np.float32)
        np.testing.assert_array_equal(xyz, [[1.5, 2, 3], [4, 5, 6]])
        self.assertEqual(names, ["P1/1", ""])
        self.assertEqual(hc.markers_array(r, {"P1": ["P1_1", "P1_2"]})[1], ["P1_2", ""])
        self.assertEqual(hc.markers_array(results_pb2.FrameSetResult())[0].shape, (0, 3))

    def test_segment_poses(self):
        r = results_pb2.FrameSetResult()
        h = 0.5 ** 0.5  # 90 degrees about z
        r.segments.add(segment="W", valid=True, qw=h, qz=h, tx=10, ty=20, tz=30)
        r.segments.add(segment="P1", valid=False)
        p = hc.segment_poses(r)
        self.assertIsNone(p["P1"])
        np.testing.assert_allclose(p["W"] @ [1, 0, 0, 1], [10, 21, 30, 1], atol=1e-12)
        np.testing.assert_allclose(p["W"][:3, :3] @ p["W"][:3, :3].T, np.eye(3), atol=1e-12)


# --- handscand itself -------------------------------------------------------------------------

DAEMON = {}  # tmp, proc, target, log, why


def daemon_why():
    if not os.access(HANDSCAN, os.X_OK):
        return "HANDSCAN does not name the built handscan tool (ctest sets it)"
    if not os.access(HANDSCAND, os.X_OK):
        return "HANDSCAND does not name the built daemon (ctest sets it)"
    r = run([HANDSCAND, "--help"])
    if "--listen" not in r.stdout:
        return "handscand has no --listen yet"
    return None


def log_tail():
    try:
        with open(DAEMON["log"], errors="replace") as f:
            return f.read()[-2000:]
    except OSError:
        return ""


class DaemonTest(unittest.TestCase):
    """One handscand for the class; every test leaves no session running."""

    @classmethod
    def setUpClass(cls):
        why = daemon_why()
        if why:
            raise unittest.SkipTest(why)
        tmp = tempfile.mkdtemp(prefix="handscan-py-client-")
        clip = os.path.join(tmp, "clip")
        DAEMON.update(tmp=tmp, log=os.path.join(tmp, "handscand.log"),
                      sock=os.path.join(tmp, "hs.sock"), data=os.path.join(tmp, "data"))
        DAEMON["target"] = "unix:" + DAEMON["sock"]
        r = run([HANDSCAN, "sim", "generate", "--preset", "ideal", "--out", clip, "--poses", "2", "--width", "320",
                 "--height", "240", "--cameras", "6", "--detail", "1", "--no-surface",
                 "--force"])
        if r.returncode != 0:
            raise RuntimeError("handscan sim generate failed:\n" + r.stderr)
        log = open(DAEMON["log"], "w")
        DAEMON["proc"] = subprocess.Popen(
            [HANDSCAND, "--config", os.path.join(SOURCE, "deploy", "sim-rig.yaml"),
             "--clip", clip, "--listen", DAEMON["target"], "--data", DAEMON["data"]],
            stdout=log, stderr=subprocess.STDOUT)
        log.close()
        cls.client = Client(DAEMON["target"], operator="test@handscan", timeout=10)
        deadline = time.monotonic() + 30
        while True:
            if DAEMON["proc"].poll() is not None:
                cls.tearDownClass()
                raise RuntimeError("handscand exited (%d) before answering:\n%s"
                                   % (DAEMON["proc"].returncode, log_tail()))
            try:
                Client(DAEMON["target"], timeout=1).status()
                break
            except RpcError as e:
                if time.monotonic() > deadline:
                    cls.tearDownClass()
                    raise RuntimeError("handscand did not answer GetStatus on %s in 30 s (%s):"
                                       "\n%s" % (DAEMON["target"], e, log_tail()))
                time.sleep(0.2)

    @classmethod
    def tearDownClass(cls):
        if getattr(cls, "client", None):
            cls.client.close()
        p = DAEMON.get("proc")
        if p and p.poll() is None:
            p.terminate()
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        if DAEMON.get("tmp") and not os.environ.get("HANDSCAN_KEEP_TMP"):
            shutil.rmtree(DAEMON["tmp"], ignore_errors=True)

    def tearDown(self):
        try:
            if self.client.status().session_running:
                self.client.stop_session()
        except RpcError:
            pass

    def wait_finished(self, name, seconds=30):
        deadline = time.monotonic() + seconds
        while True:
            info = self.client.session(name)
            if info.state not in (rig_pb2.SESSION_STATE_STARTING, rig_pb2.SESSION_STATE_RUNNING,
                                  rig_pb2.SESSION_STATE_STOPPING):
                return info
            if time.monotonic() > deadline:
                self.fail("session %s still %s after %g s" % (
                    name, rig_pb2.SessionState.Name(info.state), seconds))
            time.sleep(0.1)

    def test_status_and_rig(self):
        s = self.client.status()
        self.assertFalse(s.session_running)
        self.assertEqual(len(s.cameras), 6)
        rig = self.client.rig()
        self.assertEqual([c.name for c in rig.cameras], ["cam_%02d" % i for i in range(6)])
        self.assertEqual(os.path.realpath(rig.storage_root), os.path.realpath(DAEMON["data"]))

    def test_whole_session(self):
        c = self.client
        seqs = []
        with c.watch_results(seconds=30) as results:
            info = c.start_session("py_client", rate_hz=20, frames=40, record_frames=True,
                                   metadata={"purpose": "test_client"})
            self.assertEqual(info.name, "py_client")
            self.assertIn(info.state, (rig_pb2.SESSION_STATE_STARTING,
                                       rig_pb2.SESSION_STATE_RUNNING))
            for r in results:
                self.assertEqual(r.session, "py_client")
                seqs.append(r.seq)
                if len(seqs) == 10:
                    break
        self.assertEqual(len(seqs), 10, "10 results within 30 s")
        self.assertEqual(seqs, sorted(seqs), "results in trigger order")
        # frames=40: the session stops itself after its 40th trigger.
        info = self.wait_finished("py_client")
        self.assertEqual(info.state, rig_pb2.SESSION_STATE_FINISHED, info.error)
        self.assertEqual(info.triggers, 40)
        self.assertEqual(info.complete + info.partial, 40)
        self.assertEqual(info.recorded, 40)
        self.assertTrue(info.raw_frames)
        self.assertFalse(info.incomplete)
        self.assertEqual(info.metadata["purpose"], "test_client")
        self.assertEqual(info.started_by, "test@handscan")
        self.assertIn("py_client", [x.name for x in c.sessions()])
        s = handscan.open_session(info.path)
        self.assertEqual(len(s.sets), 40)
        self.assertEqual(s.problems, [])
        self.assertEqual(s.frame(s.sets[0].seq, "cam_00").shape, (240, 320))

    def test_stop_session_stops_a_running_session(self):
        c = self.client
        with c.watch_results(seconds=30) as results:
            c.start_session("py_stop", rate_hz=20)
            n = 0
            for _ in results:
                n += 1
                if n == 5:
                    break
        self.assertEqual(n, 5, "5 results within 30 s")
        info = c.stop_session()
        self.assertEqual(info.name, "py_stop")
        self.assertEqual(info.state, rig_pb2.SESSION_STATE_FINISHED, info.error)
        self.assertGreaterEqual(info.triggers, 5)
        self.assertFalse(c.status().session_running)
        self.assertEqual(c.session("py_stop").triggers, info.triggers)

    def test_bad_rate_is_invalid_argument_naming_the_field(self):
        with self.assertRaises(RpcError) as cm:
            self.client.start_session("py_bad_rate", rate_hz=-1)
        self.assertEqual(cm.exception.code(), grpc.StatusCode.INVALID_ARGUMENT, str(cm.exception))
        self.assertIn("rate_hz", cm.exception.details())
        self.assertIn("-1", cm.exception.details())
        self.assertFalse(self.client.status().session_running, "a rejected call changes nothing")
        self.assertNotIn("py_bad_rate", [x.name for x in self.client.sessions()])

    def test_stop_without_a_session_is_failed_precondition(self):
        self.assertFalse(self.client.status().session_running)
        with self.assertRaises(RpcError) as cm:
            self.client.stop_session()
        self.assertEqual(cm.exception.code(), grpc.StatusCode.FAILED_PRECONDITION,
                         str(cm.exception))

    def test_example_script(self):
        env = dict(os.environ)
        r = run([sys.executable, EXAMPLE, "--target", DAEMON["target"], "--name", "py_example",
                 "--rate", "20", "--raw", "--seconds", "2"], timeout=60, env=env)
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        lines = r.stdout.splitlines()
        self.assertTrue(any(x.startswith("seq ") for x in lines), r.stdout)
        self.assertTrue(lines[-1].startswith("session py_example: "), r.stdout)
        self.assertFalse(self.client.status().session_running)
        # An RPC error: exit 1 with CODE: details.
        r = run([sys.executable, EXAMPLE, "--target", DAEMON["target"], "--name", "py_example2",
                 "--rate", "-1"], timeout=60, env=env)
        self.assertEqual(r.returncode, 1, r.stdout + r.stderr)
        self.assertIn("INVALID_ARGUMENT: ", r.stderr)


class DaemonTlsTest(unittest.TestCase):
    """handscand on 127.0.0.1 with TLS, client certificates and tokens from
    deploy/make-credentials.sh: what each missing credential gets."""

    @classmethod
    def setUpClass(cls):
        why = daemon_why() or (None if shutil.which("openssl") else "openssl missing")
        if why:
            raise unittest.SkipTest(why)
        cls.tmp = d = tempfile.mkdtemp(prefix="handscan-py-tls-")
        cls.proc = None
        r = run([HANDSCAN, "sim", "generate", "--preset", "ideal", "--out", os.path.join(d, "clip"), "--poses", "1",
                 "--width", "160", "--height", "120", "--cameras", "2", "--detail", "1",
                 "--no-surface"])
        if r.returncode != 0:
            raise RuntimeError("handscan sim generate failed:\n" + r.stderr)
        cred = cls.cred = os.path.join(d, "cred")
        r = run(["bash", os.path.join(SOURCE, "deploy", "make-credentials.sh"), "--out", cred,
                 "--host", "rig.test", "--token", "alice:operator", "--token", "wall:viewer",
                 "--client", "alice"])
        if r.returncode != 0:
            raise RuntimeError("make-credentials.sh failed:\n" + r.stderr)
        with socket.socket() as sk:
            sk.bind(("127.0.0.1", 0))
            port = sk.getsockname()[1]
        cls.target = "127.0.0.1:%d" % port
        config = os.path.join(d, "tls-rig.yaml")
        with open(os.path.join(SOURCE, "deploy", "sim-rig.yaml")) as f:
            text = f.read()
        with open(config, "w") as f:
            f.write(text + "\nservice:\n  listen: %s\n  tls:\n    cert: %s/server.crt\n"
                    "    key: %s/server.key\n    client_ca: %s/ca.crt\n  tokens: %s/tokens\n"
                    % (cls.target, cred, cred, cred, cred))
        cls.log = os.path.join(d, "handscand.log")
        with open(cls.log, "w") as log:
            cls.proc = subprocess.Popen(
                [HANDSCAND, "--config", config, "--clip", os.path.join(d, "clip"), "--data",
                 os.path.join(d, "data")], stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while True:
            try:
                with cls.connect(timeout=1) as c:
                    c.status()
                break
            except RpcError as e:
                if cls.proc.poll() is not None or time.monotonic() > deadline:
                    cls.tearDownClass()
                    raise RuntimeError("handscand (TLS) did not answer on %s (%s)"
                                       % (cls.target, e))
                time.sleep(0.2)

    @classmethod
    def tearDownClass(cls):
        if cls.proc and cls.proc.poll() is None:
            cls.proc.terminate()
            try:
                cls.proc.wait(20)
            except subprocess.TimeoutExpired:
                cls.proc.kill()
                cls.proc.wait()
        if not os.environ.get("HANDSCAN_KEEP_TMP"):
            shutil.rmtree(cls.tmp, ignore_errors=True)

    @classmethod
    def connect(cls, token="alice", client_cert=True, timeout=5, **kw):
        kw.setdefault("ca", os.path.join(cls.cred, "ca.crt"))
        if token:
            kw["token_file"] = os.path.join(cls.cred, "tokens.d", token + ".token")
        if client_cert:
            kw.update(cert=os.path.join(cls.cred, "clients", "alice.crt"),
                      key=os.path.join(cls.cred, "clients", "alice.key"))
        return Client(cls.target, timeout=timeout, **kw)

    def code(self, f):
        with self.assertRaises(RpcError) as cm:
            f()
        return cm.exception.code()

    def test_operator_token_certificate_and_server_name(self):
        with self.connect(server_name="rig.test") as c:
            self.assertEqual(len(c.rig().cameras), 2)
            self.assertEqual(c.take_control().holder, "alice")  # the token's name
            c.release_control()

    def test_viewer_reads_status_but_no_control(self):
        with self.connect(token="wall") as c:
            c.status()
            self.assertEqual(self.code(c.rig), grpc.StatusCode.PERMISSION_DENIED)

    def test_refused_without_token_certificate_or_the_right_name(self):
        with self.connect(token=None) as c:
            self.assertEqual(self.code(c.status), grpc.StatusCode.UNAUTHENTICATED)
        with Client(self.target, ca=os.path.join(self.cred, "ca.crt"), token="ab" * 32,
                    cert=os.path.join(self.cred, "clients", "alice.crt"),
                    key=os.path.join(self.cred, "clients", "alice.key")) as c:
            self.assertEqual(self.code(c.status), grpc.StatusCode.UNAUTHENTICATED)
        with self.connect(client_cert=False, timeout=3) as c:
            self.assertEqual(self.code(c.status), grpc.StatusCode.UNAVAILABLE)
        with self.connect(server_name="other.test", timeout=3) as c:
            self.assertEqual(self.code(c.status), grpc.StatusCode.UNAVAILABLE)


if __name__ == "__main__":
    unittest.main()
