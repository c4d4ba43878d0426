"""Seeded mutations of every file the Python readers parse: a session store (store.json,
sets.jsonl, manifest.json, a segment), rig.yaml, a depth .npy, a PLY and an analysis folder.
Each read either works or raises ValueError (KeyError for a record the log does not have);
never another exception. Needs no C++ tool; a few seconds."""

import os
import random
import re
import shutil
import tempfile
import traceback
import unittest
import warnings

from needs import NUMPY_MISSING, module_or_skip

np = module_or_skip("numpy", NUMPY_MISSING)

import handscan
from handscan import analysis as an
from handscan import clip as hc
from handscan import ply as plyio
from handscan import session as hs
from store_maker import StoreMaker

ROUNDS = 120  # mutations per file kind; a failure prints the seed and round to replay it
NUMBERS = [b"99999999999999999999999", b"-1", b"0", b"4294967296", b"18446744073709551616",
           b"1e400", b"-0.5", b"NaN"]


def mutate(rng, data):
    """data cut, flipped, grown, shrunk, a number made huge or negative, or a run repeated."""
    b = bytearray(data)
    kind = rng.randrange(6)
    if not b:
        return bytes(rng.randrange(256) for _ in range(rng.randint(0, 16)))
    if kind == 0:
        return bytes(b[:rng.randrange(len(b))])
    if kind == 1:
        for _ in range(rng.randint(1, 8)):
            b[rng.randrange(len(b))] = rng.randrange(256)
    elif kind == 2:
        i = rng.randrange(len(b))
        b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 20)))
    elif kind == 3:
        i = rng.randrange(len(b))
        del b[i:i + rng.randint(1, 40)]
    elif kind == 4:
        runs = list(re.finditer(rb"\d+", bytes(b)))
        if runs:
            m = rng.choice(runs)
            b[m.start():m.end()] = rng.choice(NUMBERS)
    else:
        i = rng.randrange(len(b))
        b[i:i] = b[i:i + rng.randint(1, 200)]
    return bytes(b)


class FuzzTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="handscan-fuzz-")
        warnings.simplefilter("ignore")  # numpy's overflow warnings on purpose-made values
        self.addCleanup(warnings.resetwarnings)

    def tearDown(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    def fuzz(self, path, read, seed, rounds=ROUNDS):
        """Writes `rounds` mutations of the file at path, calling read() after each; puts the
        file back after."""
        with open(path, "rb") as f:
            original = f.read()
        rng = random.Random(seed)
        try:
            for n in range(rounds):
                with open(path, "wb") as f:
                    f.write(mutate(rng, original))
                try:
                    read()
                except ValueError:
                    pass
                except Exception as e:  # noqa: BLE001 - what this test is for
                    self.fail("%s, seed %d round %d: %s: %s\n%s" % (
                        os.path.basename(path), seed, n, type(e).__name__, e,
                        traceback.format_exc()))
        finally:
            with open(path, "wb") as f:
                f.write(original)

    def test_session_store_files(self):
        session = os.path.join(self.dir, "s")
        m = StoreMaker(session, ["cam_00", "cam_01"])
        for seq in range(3):
            m.add_set(seq, {c: np.full((4, 6), seq * 2 + c, np.uint8) for c in range(2)})
        m.add_dropped(3)

        def read():
            s = handscan.open_session(session)
            s.check()
            s.check(verify_payload=False)
            hs.summary(s)
            try:
                s.timestamps
            except ValueError:
                pass
            for x in s.sets:
                for c in x.present:
                    for verify in (True, False):
                        try:
                            s.header(x.seq, c)
                            s.frame(x.seq, c, verify=verify)
                        except ValueError:
                            pass
        for seed, name in enumerate(("store.json", "sets.jsonl", "manifest.json",
                                     os.path.join("frames", "cam_00", "seg_000000.hsr"))):
            with self.subTest(name):
                self.fuzz(os.path.join(session, name), read, seed)

    def test_rig_yaml(self):
        import test_clip
        path = os.path.join(self.dir, "rig.yaml")
        with open(path, "w") as f:
            f.write(test_clip.rig_yaml())
        self.fuzz(path, lambda: hc.check_rig(hc.read_opencv_yaml(path), path), 10)

    def test_depth_npy(self):
        path = os.path.join(self.dir, "d.npy")
        np.save(path, np.zeros((4, 5), np.float32))
        self.fuzz(path, lambda: hc.read_depth(path), 11)

    def test_ply(self):
        path = os.path.join(self.dir, "m.ply")
        plyio.write_ply(path, {"x": np.arange(5, dtype=np.float32),
                               "y": np.zeros(5, np.float32), "z": np.ones(5, np.float32),
                               "red": np.arange(5, dtype=np.uint8)},
                        faces=[[0, 1, 2], [2, 3, 4]])
        self.fuzz(path, lambda: plyio.read_ply(path), 12)

    def test_analysis_folder(self):
        import test_analysis_report
        folder = os.path.join(self.dir, "a")
        os.makedirs(folder)
        test_analysis_report.make_analysis(folder)

        def read():
            a = an.open_analysis(folder)
            for get in (lambda: a.points, lambda: a.point_stats, lambda: a.deformation,
                        lambda: a.feature, lambda: a.pose_params, lambda: a.r2,
                        lambda: a.segment_shape("T1"), lambda: a.colour_shape(),
                        lambda: a.counted(3)):
                try:
                    get()
                except (ValueError, KeyError):  # KeyError: T1 renamed by the mutation
                    pass
        for seed, name in enumerate(("summary.json", "points.csv", "point_stats.csv",
                                     "pose_params.csv", "r2.csv", "deformation.npy",
                                     os.path.join("segments", "T1.ply"),
                                     "pose_0011_colour.ply"), 20):
            with self.subTest(name):
                self.fuzz(os.path.join(folder, name), read, seed, rounds=ROUNDS // 3)


if __name__ == "__main__":
    unittest.main()
