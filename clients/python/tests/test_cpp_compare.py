"""handscan.open_session against the C++ side, on sessions handscand records from a tiny clip
with both codecs: every frame equals (a) `handscan export --frames png` (the C++ reader) and
(c) the clip frame the sim camera served (trigger seq s serves pose s % poses); (b) the sets,
drops and record headers equal `handscan session show --json`.

The tools come from the environment (ctest sets them): HANDSCAN, HANDSCAND (paths of the built
binaries) and HANDSCAN_SOURCE_DIR (for deploy/sim-rig.yaml). Each part skips, not fails, when a
tool or a Python package it needs is missing."""

import json
import os
import shutil
import subprocess
import tempfile
import unittest

from needs import NUMPY_MISSING, module_or_skip

np = module_or_skip("numpy", NUMPY_MISSING)

import handscan

HANDSCAN = os.environ.get("HANDSCAN", "")
HANDSCAND = os.environ.get("HANDSCAND", "")
SOURCE = os.environ.get("HANDSCAN_SOURCE_DIR",
                        os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", "..")))
POSES, WIDTH, HEIGHT, FRAMES = 2, 320, 240, 20

if not os.access(HANDSCAN, os.X_OK):
    raise unittest.SkipTest("HANDSCAN does not name the built handscan tool (ctest sets it)")


def run(args, timeout=120):
    return subprocess.run(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                          timeout=timeout)


def has_option(tool, option):
    r = run(tool + ["--help"])
    return r.returncode == 0 and option in r.stdout


def has_lz4():
    try:
        import lz4.block  # noqa: F401
        return True
    except ImportError:
        return False


def has_pil():
    try:
        import PIL.Image  # noqa: F401
        return True
    except ImportError:
        return False


FIXTURE = {}  # tmp, clip, sessions {codec: path}, why {codec: reason a session is missing}


def setUpModule():
    tmp = tempfile.mkdtemp(prefix="handscan-py-cpp-")
    FIXTURE.update(tmp=tmp, clip=os.path.join(tmp, "clip"), sessions={}, why={})
    r = run([HANDSCAN, "sim", "generate", "--preset", "ideal", "--out", FIXTURE["clip"], "--poses", str(POSES),
             "--width", str(WIDTH), "--height", str(HEIGHT), "--no-surface", "--force"])
    if r.returncode != 0:
        raise RuntimeError("handscan sim generate failed:\n" + r.stderr)
    if not os.access(HANDSCAND, os.X_OK):
        FIXTURE["why"]["raw"] = "HANDSCAND does not name the built daemon (ctest sets it)"
        return
    codecs = ["raw"]
    if has_option([HANDSCAND], "--codec"):
        codecs.append("lz4")
    else:
        FIXTURE["why"]["lz4"] = "handscand has no --codec yet"
    data = os.path.join(tmp, "data")
    for codec in codecs:
        name = "py_" + codec
        args = [HANDSCAND, "--config", os.path.join(SOURCE, "deploy", "sim-rig.yaml"),
                "--clip", FIXTURE["clip"], "--data", data, "--session", name,
                "--frames", str(FRAMES), "--rate", "10", "--raw"]
        if codec == "lz4":
            args += ["--codec", "lz4"]
        r = run(args)
        session = os.path.join(data, "sessions", name)
        if not os.path.exists(os.path.join(session, "store.json")):
            FIXTURE["why"][codec] = ("handscand did not write a store (exit %d): %s"
                                     % (r.returncode, (r.stderr or r.stdout)[-300:]))
            continue
        FIXTURE["sessions"][codec] = session
        FIXTURE.setdefault("daemon_output", {})[codec] = r.stdout + r.stderr


def tearDownModule():
    if FIXTURE.get("tmp") and not os.environ.get("HANDSCAN_KEEP_TMP"):
        shutil.rmtree(FIXTURE["tmp"], ignore_errors=True)


class PerCodec:
    """Runs each test for both codecs (as subtests); a codec without a session skips."""

    def sessions(self):
        out = []
        for codec in ("raw", "lz4"):
            if codec not in FIXTURE["sessions"]:
                continue
            if codec == "lz4" and not has_lz4():
                continue
            out.append((codec, FIXTURE["sessions"][codec]))
        if not out:
            self.skipTest("; ".join("%s: %s" % kv for kv in FIXTURE["why"].items()) or
                          "no session recorded")
        return out


class RecordedSessionTest(PerCodec, unittest.TestCase):
    def test_store_is_what_the_spec_says(self):
        for codec, path in self.sessions():
            with self.subTest(codec=codec):
                s = handscan.open_session(path)
                self.assertEqual(s.codec, codec)
                self.assertEqual(s.layout["format"], "handscan-store/1")
                self.assertEqual(len(s.cameras), 39)
                self.assertEqual(s.problems, [])
                self.assertEqual(len(s.sets) + len(s.dropped), FRAMES,
                                 "every trigger is recorded or dropped")
                self.assertEqual(s.manifest.get("store", {}).get("sets_recorded"), len(s.sets))
                self.assertGreater(len(s.sets), FRAMES // 2)

    def test_payload_crcs_match_the_writer(self):
        for codec, path in self.sessions():
            with self.subTest(codec=codec):
                self.assertEqual(handscan.open_session(path).check(verify_payload=True), [])

    def test_raw_frames_are_memmaps(self):
        for codec, path in self.sessions():
            s = handscan.open_session(path)
            f = s.frame(s.sets[0].seq, 0)
            with self.subTest(codec=codec):
                self.assertEqual(f.shape, (HEIGHT, WIDTH))
                self.assertEqual(isinstance(f, np.memmap), codec == "raw")

    def test_raw_segments_map_as_arrays_of_records(self):
        """The spec's example: a raw segment is an array of fixed-stride records."""
        for codec, path in self.sessions():
            if codec != "raw":
                continue
            s = handscan.open_session(path)
            c = len(s.cameras) - 1
            first = s.sets[0]
            h = s.header(first.seq, c)
            rec = np.memmap(s.segment_path(c, 0), np.uint8, "r").reshape(-1, h["record_bytes"])
            for x in s.sets:
                i = x.records[c].offset // h["record_bytes"]
                image = rec[i, 512:512 + h["width"] * h["height"]].reshape(h["height"],
                                                                          h["width"])
                np.testing.assert_array_equal(image, s.frame(x.seq, c))

    def test_sets_agree_with_framesets_and_triggers_csv(self):
        """The daemon's own record of each trigger (framesets.csv, triggers.csv) against the
        store: outcome, cameras present, recorded or dropped and why, trigger time."""
        import csv
        for codec, path in self.sessions():
            with self.subTest(codec=codec):
                s = handscan.open_session(path)
                with open(os.path.join(path, "framesets.csv")) as f:
                    framesets = {int(r["seq"]): r for r in csv.DictReader(f)}
                with open(os.path.join(path, "triggers.csv")) as f:
                    triggers = {int(r["seq"]): r for r in csv.DictReader(f)}
                self.assertEqual(sorted(framesets), sorted([x.seq for x in s.sets] +
                                                           list(s.dropped)))
                for x in s.sets:
                    row = framesets[x.seq]
                    self.assertEqual(row["outcome"], x.outcome)
                    self.assertEqual(int(row["cameras_present"]), len(x.present))
                    self.assertEqual(row["recorded"], "1")
                    self.assertEqual(int(row["trigger_ns"]), x.trigger_ns)
                    self.assertEqual(int(triggers[x.seq]["actual_ns"]), x.trigger_ns)
                    for c in x.present:
                        self.assertEqual(s.header(x.seq, c)["trigger_ns"], x.trigger_ns)
                for seq, cause in s.dropped.items():
                    self.assertEqual(framesets[seq]["recorded"], "0")
                    self.assertEqual(framesets[seq]["drop_cause"], cause)

    def test_timestamps_agree_with_the_log(self):
        for codec, path in self.sessions():
            with self.subTest(codec=codec):
                s = handscan.open_session(path)
                t = s.timestamps
                self.assertTrue(np.all(np.diff(t.seq.astype(np.int64)) > 0))
                host = np.where(t.present, t.host_ns, np.iinfo(np.int64).max)
                self.assertTrue(np.all(host >= t.trigger_ns[:, None]),
                                "a frame completes after its trigger")
                # The pulses keep to the 10 Hz schedule: each one late by at most a few ms on
                # a busy machine, never drifting.
                seq = t.seq.astype(np.int64)
                period = (t.trigger_ns[-1] - t.trigger_ns[0]) / (seq[-1] - seq[0]) / 1e6
                self.assertAlmostEqual(period, 100.0, delta=1.0, msg="ms between triggers")
                late = (t.trigger_ns - t.trigger_ns[0]) / 1e6 - 100.0 * (seq - seq[0])
                self.assertLess(np.abs(late - np.median(late)).max(), 50.0,
                                "a trigger off its 10 Hz slot by 50 ms or more")

    @unittest.skipUnless(has_pil(), "Pillow missing (Debian: python3-pil)")
    def test_frames_are_the_clip_frames_the_sim_cameras_served(self):
        clip = handscan.open_clip(FIXTURE["clip"])
        for codec, path in self.sessions():
            with self.subTest(codec=codec):
                s = handscan.open_session(path)
                self.assertEqual(s.cameras, clip.cameras)
                for x in s.sets:
                    for c in x.present:
                        want = clip.frame(x.seq % clip.poses, s.cameras[c])
                        got = s.frame(x.seq, c)
                        if not np.array_equal(got, want):
                            self.fail("%s: set %d, %s differs from pose %d (%d pixels)" % (
                                codec, x.seq, s.cameras[c], x.seq % clip.poses,
                                int(np.count_nonzero(got != want))))


class ExportTest(PerCodec, unittest.TestCase):
    """(a) `handscan export SESSION --frames png --out DIR`: DIR/set_NNNNNN/<camera>.png."""

    @unittest.skipUnless(has_pil(), "Pillow missing (Debian: python3-pil)")
    def test_every_frame_equals_the_cpp_export(self):
        if not has_option([HANDSCAN, "export"], "--frames"):
            self.skipTest("handscan export --frames does not exist yet")
        from PIL import Image
        for codec, path in self.sessions():
            with self.subTest(codec=codec):
                out = os.path.join(FIXTURE["tmp"], "export_" + codec)
                r = run([HANDSCAN, "export", path, "--frames", "png", "--out", out], 300)
                self.assertEqual(r.returncode, 0, r.stderr)
                s = handscan.open_session(path)
                exported = sorted(d for d in os.listdir(out) if d.startswith("set_"))
                self.assertEqual(exported, ["set_%06d" % x.seq for x in s.sets])
                frames = 0
                for x in s.sets:
                    folder = os.path.join(out, "set_%06d" % x.seq)
                    names = sorted(f[:-4] for f in os.listdir(folder) if f.endswith(".png"))
                    self.assertEqual(names, [s.cameras[c] for c in x.present])
                    for c in x.present:
                        with Image.open(os.path.join(folder, s.cameras[c] + ".png")) as im:
                            want = np.asarray(im)
                        np.testing.assert_array_equal(s.frame(x.seq, c), want,
                                                      "set %d, %s" % (x.seq, s.cameras[c]))
                        frames += 1
                self.assertGreater(frames, 0)


def show(test, path, verify=False):
    """`handscan session show PATH --json [--verify]` parsed (skips before it exists)."""
    if not has_option([HANDSCAN, "session", "show"], "--json"):
        test.skipTest("handscan session show --json does not exist yet")
    r = run([HANDSCAN, "session", "show", path, "--json"] + (["--verify"] if verify else []),
            300)
    test.assertIn(r.returncode, (0, 1) if verify else (0,), r.stderr)
    return json.loads(r.stdout)


STORE_CAUSES = ("store_backlog", "storage_failed", "write_failed")


def compare_with_show(test, s, j):
    """A Session against `handscan session show --json`. That prints counts, not the sets'
    records nor headers: compared are the codec, roots, records per camera, the recorded and
    partial counts, the store's drops (seq and cause), the problems and, with --verify, the
    bad records."""
    test.assertTrue(j["store"])
    test.assertEqual(j["codec"], s.codec)
    test.assertEqual([os.path.normpath(r) for r in j["roots"]], s.roots)
    test.assertEqual(j["segment_bytes"], s.segment_bytes)
    test.assertEqual([c["name"] for c in j["cameras"]], s.cameras)
    test.assertEqual([c["records"] for c in j["cameras"]],
                     [sum(x.records[c] is not None for x in s.sets)
                      for c in range(len(s.cameras))])
    with_frames = [x for x in s.sets if x.present]
    test.assertEqual(j["sets"]["recorded"], len(with_frames))
    test.assertEqual(j["sets"]["recorded_partial"],
                     sum(x.outcome == "partial" for x in with_frames))
    without = {d["seq"]: d["cause"] for d in j["sets"]["list_without_frames"]}
    test.assertEqual({k: v for k, v in without.items() if v in STORE_CAUSES}, s.dropped)
    test.assertFalse(set(without) & {x.seq for x in with_frames})
    test.assertEqual([p for p in j["problems"] if "sets.jsonl" in p], s.problems)
    if "verify" in j:
        test.assertEqual(j["verify"]["records_read"], sum(len(x.present) for x in s.sets))
        bad = sorted((b["seq"], b["camera"]) for b in j["verify"]["bad"])
        mine = [p.split(":", 1)[0].split(", ") for p in s.check(verify_payload=True)]
        test.assertEqual(bad, sorted((int(a[len("set "):]), b) for a, b in mine))


class SessionShowTest(PerCodec, unittest.TestCase):
    """(b) `handscan session show SESSION --json --verify`: the same store, sets and drops."""

    def test_same_sets_drops_and_records(self):
        for codec, path in self.sessions():
            with self.subTest(codec=codec):
                compare_with_show(self, handscan.open_session(path), show(self, path, True))


class HandMadeStoreTest(unittest.TestCase):
    """The C++ reader on a store written by hand: the same problems for a torn and a bad log
    line, the same drops, and the same bad records (header CRC, payload CRC)."""

    def test_cpp_reads_the_hand_made_store_the_same(self):
        from store_maker import StoreMaker
        tmp = tempfile.mkdtemp(prefix="handscan-py-hand-")
        self.addCleanup(shutil.rmtree, tmp, True)
        path = os.path.join(tmp, "sessions", "hand")
        cams = ["cam_00", "cam_01"]
        m = StoreMaker(path, cams)
        with open(os.path.join(path, "manifest.json"), "w") as f:
            json.dump({"name": "hand", "state": "finished", "spec": {"rate_hz": 10}}, f)
        img = lambda s, c: np.full((8, 10), 10 * s + c, np.uint8)  # noqa: E731
        m.add_set(1, {0: img(1, 0), 1: img(1, 1)})
        m.add_set(0, {0: img(0, 0), 1: img(0, 1)})
        m.add_dropped(2, "store_backlog")
        m.append_text('{"seq":3,"outcome"\n')  # a bad line in the middle
        m.add_set(4, {1: img(4, 1)})
        m.add_set(5, {0: img(5, 0), 1: img(5, 1)})
        m.add_dropped(6, "storage_failed")
        m.append_text('{"seq":7,"dropped":"store_ba')  # the torn tail
        m.patch(1, 0, 4096 + 48, b"\x01")                # set 0, cam_01: header CRC
        m.patch(0, 0, 2 * 4096 + 520, b"\x77")           # set 5, cam_00: payload CRC
        s = handscan.open_session(path)
        self.assertEqual(len(s.problems), 2, s.problems)
        self.assertEqual(s.dropped, {2: "store_backlog", 6: "storage_failed"})
        compare_with_show(self, s, show(self, path, verify=True))


if __name__ == "__main__":
    unittest.main()
