"""handscan.open_session on stores written by hand from docs/session-format.md: what it
reads back, and how it reports torn logs and corrupt records. Needs no C++ tool."""

import io
import json
import os
import shutil
import struct
import tempfile
import unittest
from contextlib import redirect_stdout

from needs import NUMPY_MISSING, module_or_skip, optional_module

np = module_or_skip("numpy", NUMPY_MISSING)
HAVE_LZ4 = optional_module("lz4.block") is not None

import handscan
from handscan import crc32c as crc
from handscan import session as hs
from store_maker import StoreMaker, crc32c_bitwise

needs_lz4 = unittest.skipUnless(HAVE_LZ4, "python-lz4 missing (Debian: python3-lz4)")

CAMS = ["cam_00", "cam_01", "cam_02"]


def image(seq, c, h=12, w=16, channels=1):
    rng = np.random.default_rng(1000 * seq + c)
    shape = (h, w) if channels == 1 else (h, w, channels)
    a = rng.integers(0, 256, size=shape, dtype=np.uint8)
    a[: h // 2] = 0  # a compressible half, like the dark background of a view
    return a


class TempDir(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="handscan-py-")
        self.session = os.path.join(self.dir, "sessions", "demo")

    def tearDown(self):
        shutil.rmtree(self.dir, ignore_errors=True)


class Crc32cTest(unittest.TestCase):
    def test_check_value(self):
        self.assertEqual(crc.crc32c(b"123456789"), 0xE3069283)
        self.assertEqual(crc32c_bitwise(b"123456789"), 0xE3069283)

    def test_rows_and_lanes_agree_with_bytewise(self):
        rng = np.random.default_rng(7)
        data = rng.integers(0, 256, size=100_003, dtype=np.uint8)
        self.assertEqual(crc.crc32c_large(data), crc.crc32c(data))
        rows = data[:140 * 50].reshape(50, 140)
        self.assertEqual([int(v) for v in crc.crc32c_rows(rows)],
                         [crc32c_bitwise(r.tobytes()) for r in rows])
        self.assertEqual(crc.crc32c(data[10:20], crc.crc32c(data[:10])), crc.crc32c(data[:20]))


class RawStoreTest(TempDir):
    """3 cameras, raw: sets logged out of order, one dropped, one partial, a torn last line."""

    def setUp(self):
        super().setUp()
        m = StoreMaker(self.session, CAMS)
        self.images = {s: {c: image(s, c) for c in range(3)} for s in range(5)}
        m.add_set(1, self.images[1])
        m.add_set(0, self.images[0])   # sets finish out of order
        m.add_dropped(2, "store_backlog")
        m.add_set(3, {0: self.images[3][0], 2: self.images[3][2]}, status={2: 4})
        m.add_set(4, self.images[4])
        m.add_dropped(5, "write_failed")
        m.append_text('{"seq":6,"outcome":"complete","trigger_ns":17,"rec')  # kill -9 here
        self.maker = m

    def test_sets_in_seq_order_with_their_records(self):
        s = handscan.open_session(self.session)
        self.assertEqual(s.cameras, CAMS)
        self.assertEqual(s.codec, "raw")
        self.assertEqual(s.manifest["state"], "finished")
        self.assertEqual(s.layout["format"], "handscan-store/1")
        self.assertEqual([x.seq for x in s.sets], [0, 1, 3, 4])
        self.assertEqual(s.seqs.tolist(), [0, 1, 3, 4])
        self.assertEqual([x.outcome for x in s.sets], ["complete", "complete", "partial",
                                                       "complete"])
        self.assertEqual(s.set(3).present, [0, 2])
        self.assertIsNone(s.set(3).records[1])
        self.assertEqual(s.set(0).records[2], hs.RecordRef(2, 0, 4096))
        self.assertEqual(s.set(1).trigger_ns, 1_100_000_000)
        self.assertEqual(s.dropped, {2: "store_backlog", 5: "write_failed"})

    def test_torn_last_line_is_skipped_and_reported(self):
        s = handscan.open_session(self.session)
        self.assertEqual(len(s.problems), 1, s.problems)
        self.assertIn("sets.jsonl line 7: not a whole JSON line (a torn tail: skipped)",
                      s.problems[0])
        self.assertNotIn(6, [x.seq for x in s.sets])

    def test_raw_frames_are_memmap_views_equal_to_what_was_written(self):
        s = handscan.open_session(self.session, verify=True)
        for x in s.sets:
            for c in x.present:
                f = s.frame(x.seq, c)
                self.assertIsInstance(f, np.memmap)
                self.assertFalse(f.flags.writeable)
                self.assertFalse(f.flags.owndata)
                np.testing.assert_array_equal(f, self.images[x.seq][c])
        self.assertEqual(s.frame(4, "cam_01").shape, (12, 16))
        self.assertEqual(set(s.frames(3)), {"cam_00", "cam_02"})

    def test_headers(self):
        s = handscan.open_session(self.session)
        h = s.header(3, "cam_02")
        self.assertEqual(h["seq"], 3)
        self.assertEqual(h["camera"], 2)
        self.assertEqual(h["camera_name"], "cam_02")
        self.assertEqual(h["status"], "late")
        self.assertEqual(h["frame_id"], 65403)
        self.assertEqual(h["camera_timestamp_ns"], 3002)
        self.assertEqual(h["trigger_ns"], 1_300_000_000)
        self.assertEqual(h["host_timestamp_ns"], 1_300_005_002)
        self.assertEqual((h["format"], h["width"], h["height"], h["codec"]),
                         ("BayerRG8", 16, 12, "raw"))
        self.assertEqual(h["payload_bytes"], 192)
        self.assertEqual(h["raw_bytes"], 192)
        self.assertEqual(h["record_bytes"], 4096)

    def test_timestamps(self):
        t = handscan.open_session(self.session).timestamps
        self.assertEqual(t.seq.tolist(), [0, 1, 3, 4])
        self.assertEqual(t.trigger_ns.tolist(), [1_000_000_000 + 100_000_000 * s
                                                 for s in (0, 1, 3, 4)])
        self.assertEqual(t.present[2].tolist(), [True, False, True])
        self.assertEqual(t.host_ns[3].tolist(), [1_400_005_000, 1_400_005_001, 1_400_005_002])
        self.assertEqual(t.camera_ns[:, 0].tolist(), [0, 1000, 3000, 4000])
        self.assertEqual(t.frame_id[2].tolist(), [65403, 0, 65403])
        self.assertEqual(t.status[2].tolist(), [0, -1, 4])

    def test_missing_records_and_sets_are_key_errors(self):
        s = handscan.open_session(self.session)
        with self.assertRaisesRegex(KeyError, "no record of camera cam_01"):
            s.frame(3, 1)
        with self.assertRaisesRegex(KeyError, "dropped"):
            s.frame(2, 0)
        with self.assertRaisesRegex(KeyError, "not in"):
            s.frame(99, 0)
        with self.assertRaisesRegex(KeyError, "not a camera"):
            s.frame(0, "cam_99")

    def test_bad_header_crc_names_file_offset_and_field(self):
        self.maker.patch(1, 0, 2 * 4096 + 40, struct.pack("<q", 123))  # cam_01's 3rd record: set 4
        s = handscan.open_session(self.session)
        path = s.segment_path(1, 0)
        with self.assertRaises(ValueError) as e:
            s.frame(4, 1)
        self.assertIn("%s @ %d: header CRC" % (path, 8192), str(e.exception))
        with self.assertRaisesRegex(ValueError, "header CRC"):
            s.header(4, "cam_01")
        with self.assertRaisesRegex(ValueError, "@ 8192: header CRC"):
            s.timestamps
        np.testing.assert_array_equal(s.frame(4, 0), self.images[4][0])  # the rest reads
        bad = s.check()
        self.assertEqual(len(bad), 1, bad)
        self.assertIn("set 4, cam_01", bad[0])

    def test_bad_magic(self):
        self.maker.patch(0, 0, 0, b"XXXXXXXX")
        s = handscan.open_session(self.session)
        with self.assertRaisesRegex(ValueError, r"seg_000000.hsr @ 0: magic"):
            s.frame(1, 0)

    def test_a_corrupt_payload_raises_by_default_and_verify_false_skips_the_check(self):
        self.maker.patch(2, 0, 4096 + 512 + 100, b"\xff\x00")  # set 0 of cam_02
        path = os.path.normpath(self.maker.path(2, 0))
        for s in (handscan.open_session(self.session), hs.Session(self.session),
                  hs.open_session(self.session)):
            with self.assertRaises(ValueError) as e:
                s.frame(0, 2)
            self.assertIn("%s @ 4096: payload_crc: expected 0x" % path, str(e.exception))
            with self.assertRaisesRegex(ValueError, "@ 4096: payload_crc"):
                s.frames(0)
            np.testing.assert_array_equal(s.frame(0, 1), self.images[0][1])  # the rest reads
        fast = handscan.open_session(self.session, verify=False)
        self.assertFalse(np.array_equal(fast.frame(0, 2), self.images[0][2]))  # what it costs
        with self.assertRaisesRegex(ValueError, "payload_crc"):
            fast.frame(0, 2, verify=True)
        handscan.open_session(self.session).frame(0, 2, verify=False)
        bad = fast.check()
        self.assertEqual(len(bad), 1, bad)
        self.assertIn("set 0, cam_02: %s @ 4096: payload_crc" % path, bad[0])
        self.assertEqual(fast.check(verify_payload=False), [])

    def test_record_of_another_set_is_refused(self):
        log = os.path.join(self.session, "sets.jsonl")
        with open(log) as f:
            text = f.read()
        with open(log, "w") as f:  # point set 4's cam_00 at set 0's record
            f.write(text.replace('"seq":4,"outcome":"complete","trigger_ns":1400000000,'
                                 '"records":[[0,0,12288]',
                                 '"seq":4,"outcome":"complete","trigger_ns":1400000000,'
                                 '"records":[[0,0,4096]'))
        s = handscan.open_session(self.session)
        with self.assertRaisesRegex(ValueError, r"@ 4096: set seq: expected 4 .* \(got 0\)"):
            s.frame(4, 0)

    def test_torn_record_at_the_end_of_a_segment(self):
        path = self.maker.path(0, 0)
        os.truncate(path, 3 * 4096 + 300)  # set 4's record: header only partly there
        s = handscan.open_session(self.session)
        with self.assertRaisesRegex(ValueError, r"@ 12288: torn record: header"):
            s.frame(4, 0)
        os.truncate(path, 3 * 4096 + 600)  # header whole, payload cut
        s = handscan.open_session(self.session)
        with self.assertRaisesRegex(ValueError, r"@ 12288: torn record: payload"):
            s.frame(4, 0)

    def test_bad_line_in_the_middle_is_reported(self):
        m = self.maker
        m.append_text("\n")  # ends the torn line: it is now a whole but bad line
        m.add_set(7, {c: image(7, c) for c in range(3)})
        s = handscan.open_session(self.session)
        self.assertEqual([x.seq for x in s.sets], [0, 1, 3, 4, 7])
        self.assertEqual(len(s.problems), 1)
        self.assertIn("sets.jsonl line 7: not a whole JSON line (skipped)", s.problems[0])

    def test_whole_last_line_without_newline_is_kept_and_reported(self):
        log = os.path.join(self.session, "sets.jsonl")
        with open(log) as f:
            lines = f.read().split("\n")
        with open(log, "w") as f:  # drop the torn line, and the newline before it
            f.write("\n".join(lines[:-1]))
        s = handscan.open_session(self.session)
        self.assertEqual([x.seq for x in s.sets], [0, 1, 3, 4])
        self.assertEqual(s.dropped, {2: "store_backlog", 5: "write_failed"})
        self.assertEqual(len(s.problems), 1)
        self.assertIn("sets.jsonl line 6: no newline at the end (kept", s.problems[0])

    def test_repeated_seq_keeps_the_first_line(self):
        self.maker.append_text("\n")
        self.maker.add_dropped(1, "store_backlog")
        s = handscan.open_session(self.session)
        self.assertEqual(s.set(1).outcome, "complete")
        self.assertNotIn(1, s.dropped)
        self.assertIn("sets.jsonl line 8: set 1: listed before (skipped)", s.problems[1])

    def test_command_prints_summary_and_json(self):
        out = io.StringIO()
        with redirect_stdout(out):
            self.assertEqual(hs.main([self.session]), 0)
        self.assertIn("4 recorded (seq 0..4) (1 partial), 11 frames", out.getvalue())
        self.assertIn("dropped: 2, store_backlog 1, write_failed 1", out.getvalue())
        out = io.StringIO()
        with redirect_stdout(out):
            self.assertEqual(hs.main(["--json", "--headers", self.session]), 0)
        j = json.loads(out.getvalue())
        self.assertEqual([x["seq"] for x in j["sets"]], [0, 1, 3, 4])
        self.assertEqual(j["sets"][2]["records"], [[0, 0, 8192], [2, 0, 8192]])
        self.assertEqual(j["sets"][2]["headers"][1]["status"], "late")
        self.assertEqual(j["dropped"], [{"seq": 2, "cause": "store_backlog"},
                                        {"seq": 5, "cause": "write_failed"}])
        self.assertEqual(len(j["problems"]), 1)


class LayoutTest(TempDir):
    def test_two_roots_and_segment_rollover(self):
        other = os.path.join(self.dir, "disk1", "sessions", "demo")
        m = StoreMaker(self.session, CAMS, roots=[".", other], segment_bytes=8192)
        images = {s: {c: image(s, c, 40, 60) for c in range(3)} for s in range(4)}
        for seq in range(4):
            m.add_set(seq, images[seq])
        self.assertTrue(os.path.exists(os.path.join(other, "frames", "cam_01", "seg_000001.hsr")))
        s = handscan.open_session(self.session, verify=True)
        self.assertEqual(s.roots, [self.session, other])
        self.assertEqual(s.set(3).records[1], hs.RecordRef(1, 1, 4096))
        for seq in range(4):
            for c in range(3):
                np.testing.assert_array_equal(s.frame(seq, c), images[seq][c])
        self.assertEqual(s.timestamps.present.sum(), 12)

    def test_bad_store_json_names_the_file_and_field(self):
        with self.assertRaisesRegex(ValueError, "store.json: cannot read"):
            handscan.open_session(self.session)
        StoreMaker(self.session, CAMS)
        path = os.path.join(self.session, "store.json")
        with open(path) as f:
            j = json.load(f)
        for key, value, want in (("codec", "zstd", "codec: expected raw or lz4"),
                                 ("format", "handscan-store/2", "format: expected"),
                                 ("header_bytes", 256, "header_bytes: expected 512"),
                                 ("cameras", [], "cameras: expected"),
                                 ("roots", None, "roots: expected")):
            with open(path, "w") as f:
                json.dump(dict(j, **{key: value}), f)
            with self.assertRaises(ValueError) as e:
                handscan.open_session(self.session)
            self.assertIn(path + ": " + want, str(e.exception))
        with open(path, "w") as f:
            f.write("{")
        with self.assertRaisesRegex(ValueError, "store.json: not JSON"):
            handscan.open_session(self.session)

    def test_no_log_yet(self):
        StoreMaker(self.session, CAMS)
        s = handscan.open_session(self.session)
        self.assertEqual(s.sets, [])
        self.assertIn("sets.jsonl: missing", s.problems[0])
        self.assertEqual(s.timestamps.host_ns.shape, (0, 3))


@needs_lz4
class Lz4StoreTest(TempDir):
    """lz4: BayerRG8 as four planes, RGB8 and Mono8 and an odd-sized mosaic as they are."""

    def setUp(self):
        super().setUp()
        cams = ["bayer", "rgb", "mono", "odd_bayer"]
        self.maker = StoreMaker(self.session, cams, codec="lz4",
                                formats={0: "BayerRG8", 1: "RGB8", 2: "Mono8", 3: "BayerRG8"})
        self.images = {}
        for seq in range(3):
            self.images[seq] = {0: image(seq, 0, 24, 32), 1: image(seq, 1, 24, 32, 3),
                                2: image(seq, 2, 24, 32), 3: image(seq, 3, 13, 17)}
            self.maker.add_set(seq, self.images[seq])

    def test_frames_decode_to_what_was_written(self):
        s = handscan.open_session(self.session, verify=True)
        self.assertEqual(s.codec, "lz4")
        for seq in range(3):
            for c in range(4):
                f = s.frame(seq, c)
                self.assertEqual(f.dtype, np.uint8)
                np.testing.assert_array_equal(f, self.images[seq][c])
        self.assertEqual(s.frame(0, "rgb").shape, (24, 32, 3))
        self.assertEqual(s.frame(0, "odd_bayer").shape, (13, 17))
        h = s.header(1, "bayer")
        self.assertEqual(h["codec"], "lz4")
        self.assertLess(h["payload_bytes"], h["raw_bytes"])

    def test_planes_are_in_the_documented_order(self):
        mosaic = np.zeros((4, 4), np.uint8)
        mosaic[0::2, 0::2], mosaic[0::2, 1::2] = 1, 2   # R, G on red rows
        mosaic[1::2, 0::2], mosaic[1::2, 1::2] = 3, 4   # G on blue rows, B
        from handscan import record
        planes = record.split_bayer_planes(mosaic)
        self.assertEqual(planes.tolist(), [1] * 4 + [2] * 4 + [3] * 4 + [4] * 4)
        np.testing.assert_array_equal(record.merge_bayer_planes(planes, 4, 4), mosaic)

    def test_corrupt_lz4_payload(self):
        with open(os.path.join(self.session, "sets.jsonl")) as f:
            ref = json.loads(f.readline())
        _, seg, off = ref["records"][0]
        h = handscan.open_session(self.session).header(0, 0)
        # Garbage that keeps the header's CRC valid: rewrite the header for the new payload.
        from store_maker import pack_header
        payload = b"\xf0" * h["payload_bytes"]
        head = pack_header(0, 0, "bayer", "BayerRG8", 32, 24, "lz4", payload, 32 * 24)
        self.maker.patch(0, seg, off, bytes(head) + payload)
        s = handscan.open_session(self.session)
        with self.assertRaisesRegex(ValueError, r"seg_000000.hsr @ 0: lz4 payload"):
            s.frame(0, 0)


def replace_file(path, content):
    """Puts `content` where `path` is: None removes it, "DIR" makes it a folder, else bytes."""
    if os.path.isdir(path) and not os.path.islink(path):
        shutil.rmtree(path)
    elif os.path.lexists(path):
        os.remove(path)
    if content == "DIR":
        os.makedirs(path)
    elif content is not None:
        with open(path, "wb") as f:
            f.write(content)


class HostileStoreTest(TempDir):
    """Each file of a store missing, empty, cut, garbage or a folder: the store opens with the
    damage listed in `problems`, or open_session / frame raise ValueError naming the file;
    check() lists bad records. Never a raw OSError, KeyError, OverflowError..."""

    def setUp(self):
        super().setUp()
        self.maker = StoreMaker(self.session, CAMS)
        self.images = {s: {c: image(s, c) for c in range(3)} for s in range(3)}
        for seq in range(3):
            self.maker.add_set(seq, self.images[seq])

    def path(self, name):
        return os.path.join(self.session, name)

    def each_damage(self, where, skip=()):
        """For each way of damage: a fresh store with the file where() damaged so; yields
        (what, path)."""
        for what, content in self.damaged(where()):
            if what in skip:
                continue
            self.tearDown()
            self.setUp()
            path = where()
            replace_file(path, content)
            yield what, path

    def damaged(self, path):
        """(what, content) of the ways a file is found damaged."""
        with open(path, "rb") as f:
            data = f.read()
        return [("missing", None), ("empty", b""), ("cut mid-line", data[:len(data) // 2 + 3]),
                ("garbage bytes", b"\xff\xfe\x00\x80garbage\xc3\x28\n" * 3),
                ("a folder", "DIR"), ("deeply nested", b"[" * 100000 + b"\n"),
                ("a JSON list", b"[1, 2, 3]\n")]

    def test_a_segment_file_that_is_a_folder_is_a_problem_of_check_naming_it(self):
        seg = os.path.normpath(self.maker.path(1, 0))
        replace_file(seg, "DIR")
        s = handscan.open_session(self.session)
        bad = s.check()
        self.assertEqual(len(bad), 3, bad)
        for seq, line in enumerate(bad):
            self.assertIn("set %d, cam_01: %s: segment file: cannot open: Is a directory"
                          % (seq, seg), line)
        self.assertEqual(len(s.check(verify_payload=False)), 3)
        with self.assertRaisesRegex(ValueError, "cam_01/seg_000000.hsr: segment file: cannot "
                                    "open: Is a directory"):
            s.frame(0, "cam_01")
        with self.assertRaisesRegex(ValueError, "seg_000000.hsr: segment file"):
            s.timestamps
        np.testing.assert_array_equal(s.frame(2, 2), self.images[2][2])  # the rest reads
        out = io.StringIO()
        with redirect_stdout(out):
            self.assertEqual(hs.main(["--verify", self.session]), 1)
        self.assertIn("verify: 9 records checked, 3 bad", out.getvalue())

    def test_sets_jsonl_that_is_a_folder_is_a_value_error_naming_it(self):
        replace_file(self.path("sets.jsonl"), "DIR")
        with self.assertRaises(ValueError) as e:
            handscan.open_session(self.session)
        self.assertEqual(str(e.exception), "%s: cannot read: Is a directory"
                         % self.path("sets.jsonl"))
        out = io.StringIO()
        from contextlib import redirect_stderr
        with redirect_stderr(out):
            self.assertEqual(hs.main([self.session]), 2)
        self.assertIn("sets.jsonl: cannot read: Is a directory", out.getvalue())

    def test_damaged_sets_jsonl_is_listed_in_problems(self):
        for what, log in self.each_damage(lambda: self.path("sets.jsonl"), skip=("a folder",)):
            with self.subTest(what):  # a folder: above
                s = handscan.open_session(self.session)
                self.assertEqual(s.check(), [])
                if what == "cut mid-line":
                    self.assertEqual([x.seq for x in s.sets], [0])
                else:
                    self.assertEqual(s.sets, [])
                if what == "empty":
                    self.assertEqual(s.problems, [])
                else:
                    self.assertEqual(len(s.problems), 1 if what != "garbage bytes" else 3,
                                     s.problems)
                    self.assertTrue(s.problems[0].startswith(log), s.problems)
                hs.summary(s, headers=True)

    def test_damaged_store_json_is_a_value_error_naming_it(self):
        for what, path in self.each_damage(lambda: self.path("store.json")):
            with self.subTest(what):
                with self.assertRaises(ValueError) as e:
                    handscan.open_session(self.session)
                self.assertTrue(str(e.exception).startswith(path + ": "), str(e.exception))

    def test_deeply_nested_json_in_store_json_is_not_json(self):
        replace_file(self.path("store.json"), b"[" * 100000)
        with self.assertRaisesRegex(ValueError, r"store\.json: not JSON: nested too deeply"):
            handscan.open_session(self.session)

    def test_damaged_segment_files_are_bad_records_of_check(self):
        for what, seg in self.each_damage(lambda: os.path.normpath(self.maker.path(0, 0))):
            with self.subTest(what):
                s = handscan.open_session(self.session)
                bad = s.check()
                want = 1 if what == "cut mid-line" else 3  # cut: 2 of the 3 records whole
                self.assertEqual(len(bad), want, bad)
                for line in bad:
                    self.assertIn("cam_00: %s" % seg, line)
                self.assertRaises(ValueError, lambda: s.timestamps)

    def test_a_bad_manifest_does_not_stop_an_intact_store_from_opening(self):
        for what, path in self.each_damage(lambda: self.path("manifest.json")):
            with self.subTest(what):
                s = handscan.open_session(self.session)
                self.assertEqual([x.seq for x in s.sets], [0, 1, 2])
                self.assertEqual(s.check(), [])
                np.testing.assert_array_equal(s.frame(1, 2), self.images[1][2])
                self.assertEqual(s.manifest, {})
                if what == "missing":
                    self.assertIsNone(s.manifest_problem)
                    self.assertEqual(s.problems, [])
                else:
                    self.assertTrue(s.manifest_problem.startswith(path + ": "),
                                    s.manifest_problem)
                    self.assertIn("ignored: the store reads without it", s.manifest_problem)
                    self.assertEqual(s.problems, [s.manifest_problem])
                out = io.StringIO()
                with redirect_stdout(out):
                    self.assertEqual(hs.main([self.session]), 0)
                self.assertIn("no manifest", out.getvalue())
                with redirect_stdout(io.StringIO()):
                    self.assertEqual(hs.main(["--json", self.session]), 0)

    def test_a_missing_session_folder_names_it(self):
        missing = os.path.join(self.dir, "nope")
        with self.assertRaisesRegex(ValueError, "%s: cannot read .*No such file"
                                    % os.path.join(missing, "store.json")):
            handscan.open_session(missing)

    def test_huge_and_negative_numbers_in_log_lines_are_skipped_with_why(self):
        big = 10 ** 30
        lines = [
            {"seq": big, "outcome": "complete", "records": [[0, 0, 0]]},
            {"seq": -3, "outcome": "complete", "records": []},
            {"seq": 7, "outcome": "complete", "records": [[0, 0, 2 ** 63 + 4096]]},
            {"seq": 8, "outcome": "complete", "records": [[0, big, 0]]},
            {"seq": 9, "outcome": "complete", "records": [[big, 0, 0]]},
            {"seq": 10, "outcome": "complete", "records": [[0, -1, 0]]},
            {"seq": 11, "outcome": "complete", "records": [[0, 0, 0]], "trigger_ns": big},
            {"seq": 12, "outcome": "complete", "records": [[0, 0, 2 ** 62]]},
        ]
        for j in lines:
            self.maker.append(j)
        self.maker.append_text('{"seq": 13, "outcome": "complete", "records": [' * 5000 +
                               "\n")
        s = handscan.open_session(self.session)
        self.assertEqual([x.seq for x in s.sets], [0, 1, 2, 11, 12])
        self.assertEqual(s.set(11).trigger_ns, 0)  # not a 64-bit integer: no trigger time
        why = [p.split("sets.jsonl ", 1)[1] for p in s.problems]
        self.assertEqual(len(why), 7, why)
        self.assertIn("line 4: seq: missing or not a non-negative integer (skipped)", why[0])
        self.assertIn("line 5: seq: missing", why[1])
        for w in why[2:6]:
            self.assertIn("records: expected [camera, segment, offset]", w)
        self.assertIn("line 12: not a set line (JSON nested too deeply)", why[6])
        self.assertEqual(s.seqs.tolist(), [0, 1, 2, 11, 12])
        with self.assertRaisesRegex(ValueError, r"@ 4611686018427387904: torn record"):
            s.frame(12, 0)
        with self.assertRaisesRegex(ValueError, r"@ 4611686018427387904: torn record"):
            s.timestamps
        bad = s.check()
        self.assertEqual(len(bad), 2, bad)  # set 11's record is set 0's; set 12's is past the end
        self.assertIn("set 11, cam_00", bad[0])
        self.assertIn("set seq: expected 11", bad[0])

    def test_store_json_camera_names_that_cannot_be_folders_are_refused(self):
        path = self.path("store.json")
        with open(path) as f:
            j = json.load(f)
        for cams, want in ((["cam_00", "a\0b"], "cameras: expected a list of camera names"),
                           (["cam_00", "../x"], "cameras: expected a list of camera names"),
                           (["cam_00", ".."], "cameras: expected a list of camera names"),
                           (["cam_00", "cam_00"], "cameras: expected distinct camera names "
                                                  "(got '\"cam_00\"')"),
                           (["x" * 10000], "cameras: expected a list of camera names (got "
                                           "'[\"xxx")):
            with self.subTest(cams[-1][:10]):
                with open(path, "w") as f:
                    json.dump(dict(j, cameras=cams if cams[0] != "x" * 10000 else 5), f)
                with self.assertRaises(ValueError) as e:
                    handscan.open_session(self.session)
                self.assertIn(path + ": " + want.split(" (got")[0], str(e.exception))
        with open(path, "w") as f:
            json.dump(dict(j, roots=["a\0"]), f)
        with self.assertRaisesRegex(ValueError, r"store\.json: roots: expected a list of "
                                    "folders"):
            handscan.open_session(self.session)
        with open(path, "w") as f:
            json.dump(dict(j, cameras=["c%05d" % i for i in range(5000)] + [7]), f)
        with self.assertRaises(ValueError) as e:
            handscan.open_session(self.session)
        self.assertLess(len(str(e.exception)), 400, "a long value is cut in the message")

    def test_a_camera_name_longer_than_the_header_keeps_its_records_readable(self):
        shutil.rmtree(self.session)
        name = "caméra_été_" * 3  # 39 bytes of UTF-8: the header keeps 31, cut in a letter
        m = StoreMaker(self.session, [name])
        frame = image(0, 0)
        m.add_set(0, {0: frame})
        # store_maker cuts names by characters; the C++ writer cuts the UTF-8 at 31 bytes.
        from handscan import record
        raw = np.frombuffer(frame.tobytes(), np.uint8)
        head = record.encode_header({"seq": 0, "camera": 0, "camera_name": name,
                                     "format": "BayerRG8", "width": 16, "height": 12,
                                     "payload_bytes": 192, "raw_bytes": 192,
                                     "payload_crc": crc.crc32c(raw), "frame_id": 65400})
        m.patch(0, 0, 0, head.tobytes())
        s = handscan.open_session(self.session)
        np.testing.assert_array_equal(s.frame(0, 0), frame)
        self.assertEqual(s.check(), [])

    @needs_lz4
    def test_an_lz4_header_claiming_a_huge_frame_is_refused_before_decoding(self):
        shutil.rmtree(self.session)
        m = StoreMaker(self.session, CAMS[:1], codec="lz4")
        m.add_set(0, {0: image(0, 0)})
        from store_maker import pack_header
        payload = b"\x00" * 40
        for w, h in ((1 << 20, 1 << 20), (32768, 65535)):  # 2^40 bytes; just under 2^31
            with self.subTest(w=w):
                head = pack_header(0, 0, "cam_00", "BayerRG8", w, h, "lz4", payload, w * h)
                m.patch(0, 0, 0, bytes(head) + payload)
                s = handscan.open_session(self.session)
                with self.assertRaisesRegex(ValueError, r"seg_000000.hsr @ 0: raw bytes: "
                                            r"expected at most 11224 \(what 40 bytes of lz4 "
                                            r"can decode to\) \(got %d\)" % (w * h)):
                    s.frame(0, 0, verify=False)
                self.assertEqual(len(s.check()), 1)


if __name__ == "__main__":
    unittest.main()
