#!/usr/bin/python3
"""effects_table.py (docs/sim.md) on tiny clips: a row per clip with every figure a number, the
JSON form, and a wrong row or size refused with its name. HANDSCAN is the handscan program."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

TOOL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "effects_table.py")
HANDSCAN = os.environ.get("HANDSCAN", "")
# The smallest clips the one-shot decoder reads: 640×480, 12 cameras.
TINY = ["--width", "640", "--height", "480", "--poses", "2", "--cameras", "12"]


def run(*args):
    return subprocess.run([sys.executable, TOOL, "--handscan", HANDSCAN, *args],
                          capture_output=True, text=True)


@unittest.skipUnless(os.access(HANDSCAN, os.X_OK), "HANDSCAN is not the handscan program")
class EffectsTable(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.addCleanup(self.dir.cleanup)

    def test_a_row_per_clip_with_its_figures(self):
        r = run("--out", self.dir.name, "--rows", "ideal,room", "--json", *TINY)
        self.assertEqual(r.returncode, 0, r.stderr)
        doc = json.loads(r.stdout)  # stdout holds the JSON only
        self.assertEqual([row["row"] for row in doc["rows"]], ["ideal", "room"])
        for row in doc["rows"]:
            self.assertGreater(row["render_ms_per_frame"], 0)
            for heading in ("marker RMS (mm)", "labels correct (%)", "one-shot RMS (mm)",
                            "decoded (% of lit, visible)", "beyond 2 mm (% of decoded)",
                            "fused mesh (% of lit skin within 1 mm)"):
                self.assertIsNotNone(row[heading], (heading, row))
            self.assertLessEqual(row["labels correct (%)"], 100)
        self.assertTrue(os.path.isdir(os.path.join(self.dir.name, "room.processed")))
        with open(os.path.join(self.dir.name, "room", "clip.yaml")) as f:
            self.assertIn("level: 0.03", f.read(), "the room's light was on in its row")
        # --reuse: the clip kept, processed again.
        first = doc["rows"][0]
        png = os.path.join(self.dir.name, "ideal", "frames", "pose_0000", "cam_00.png")
        before = os.stat(png).st_mtime_ns
        processed = os.path.join(self.dir.name, "ideal.processed", "accuracy.json")
        os.remove(processed)
        r = run("--out", self.dir.name, "--rows", "ideal", "--reuse", "--json", *TINY)
        self.assertEqual(r.returncode, 0, r.stderr)
        again = json.loads(r.stdout)["rows"][0]
        self.assertEqual(os.stat(png).st_mtime_ns, before, "not rendered again")
        self.assertTrue(os.path.exists(processed), "processed again")
        self.assertEqual(again["render_ms_per_frame"], first["render_ms_per_frame"])
        self.assertEqual(again["marker RMS (mm)"], first["marker RMS (mm)"])

    def test_the_markdown_table(self):
        r = run("--out", self.dir.name, "--rows", "sensor", *TINY)
        self.assertEqual(r.returncode, 0, r.stderr)
        lines = r.stdout.splitlines()
        self.assertEqual(len(lines), 3, r.stdout)
        self.assertTrue(lines[0].startswith("| effects | marker RMS (mm) |"), lines[0])
        self.assertTrue(lines[2].startswith("| ideal + sensor |"), lines[2])

    def test_the_analysis_columns(self):
        r = run("--out", self.dir.name, "--rows", "ideal", "--analysis", "--survey-poses", "4",
                "--json", *TINY)
        self.assertEqual(r.returncode, 0, r.stderr)
        row = json.loads(r.stdout)["rows"][0]
        for heading in ("shapes' Chamfer vs --from-truth (mm)",
                        "deformation MAE vs --from-truth (mm)"):
            self.assertIsInstance(row[heading], float, (heading, row))
            self.assertGreaterEqual(row[heading], 0)
        self.assertTrue(os.path.isdir(os.path.join(self.dir.name, "ideal.survey.truth")))

    def test_a_wrong_row_or_size_is_named(self):
        for args, message in (
                (("--rows", "ideal,fog"), "--rows: unknown row 'fog'"),
                (("--poses", "0"), "--poses: must be positive, got 0"),
                (("--survey-poses", "-2"), "--survey-poses: must be positive, got -2"),
                (("--calibration", "realistic"), "--calibration: expected ROW=CLIP"),
                (("--calibration", "realistic=" + self.dir.name + "/none"),
                 "--calibration: expected ROW=CLIP")):
            r = run("--out", self.dir.name, *args)
            self.assertEqual(r.returncode, 2, args)
            self.assertIn(message, r.stderr, args)

if __name__ == "__main__":
    unittest.main()
