"""`python3 -m handscan.calibration_report` on a calibration record written by hand from the
contract of `handscan calibrate` (docs/calibration.md): three cameras, one not calibrated."""

import copy
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

import handscan
from handscan import calibration_report as cr

HAVE_MPL = importlib.util.find_spec("matplotlib") is not None
needs_mpl = unittest.skipUnless(HAVE_MPL, "matplotlib missing (Debian: python3-matplotlib)")
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(handscan.__file__)))


def camera(name, calibrated=True, problem="", rms=0.08):
    grid = [[(x + y) % 3 for x in range(16)] for y in range(12)]
    c = {"name": name, "role": "marker", "width": 1600, "height": 1200,
         "calibrated": calibrated, "problem": problem, "views": 30 if calibrated else 2,
         "steep_views": 4, "corners": 2000 if calibrated else 0, "dropped": 0,
         "rms_px": rms if calibrated else 0.0, "coverage": 0.66,
         "sigma_center_mm": 0.02, "sigma_rotation_deg": 0.01, "coverage_map": grid}
    if calibrated:
        c.update({"center_mm": [500.0, 10.0, 20.0], "axis": [-1.0, 0.0, 0.0],
                  "fx": 2667.0, "fy": 2667.0, "cx": 800.0, "cy": 600.0,
                  "dist": [-0.08, 0.05, 0.0, 0.0, 0.0]})
    return c


RECORD = {
    "format": "handscan-calibration/1", "date": "2026-12-16T12:00:00Z",
    "tool": "handscan calibrate", "input": "/tmp/cal80", "board": "charuco:11x9:20:15:DICT_5X5_100",
    "table_frame_set": 0, "table_origin_mm": [-125.0, 90.0, -30.0], "frame_sets": 80,
    "frame_sets_used": 80, "observations": 4000, "dropped": 0, "iterations": 12,
    "rms_px": 0.08, "max_rms_px": 0.3, "cameras_calibrated": 2, "cameras_total": 3,
    "complete": False, "projector": "not calibrated: copied from rig.yaml",
    "warnings": ["cam_02: not calibrated: too few views: 2 frame sets"],
    "cameras": [camera("cam_00"), camera("cam_01", problem="reprojection RMS 0.4 px", rms=0.4),
                camera("cam_02", calibrated=False, problem="too few views: 2 frame sets")]}


PROJECTOR = {
    "lit_frame_sets": 3, "frame_sets_used": 2, "observations": 30000, "dropped": 12,
    "rms_px": 0.061, "rows": True, "fy_fitted": True, "edge_points": 6024, "edge_sets": 2,
    "edge_dropped": 40, "edge_rms_rows": 0.52, "fy": 2001.2, "cy": 399.96,
    "sigma_center_mm": 0.007, "sigma_rotation_deg": 0.0006,
    "held": "p1, p2, k3",
    "nominal": "/tmp/cal80/rig.yaml", "center_mm": [60.0, -110.0, 530.0],
    "axis": [-0.1, 0.2, -0.97], "stripes": [0.0, 1.0, 0.0], "fx": 2001.0, "cx": 640.0,
    "dist": [-0.02, 0.005, 0.0, 0.0, 0.0], "warnings": [],
    "sets": [{"frame_set": 81, "board_set": 80, "views": 8, "decoded": 15000, "problem": "",
              "observations": 15000, "rms_px": 0.06, "used": True},
             {"frame_set": 83, "board_set": 82, "views": 8, "decoded": 15000, "problem": "",
              "observations": 15000, "rms_px": 0.062, "used": True},
             {"frame_set": 85, "board_set": -1, "views": 0, "decoded": 0,
              "problem": "no room-lit frame set just before it"}]}


class CalibrationReportTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="calibration_report_")
        self.path = os.path.join(self.dir, "rig_calibration.json")

    def tearDown(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    def write(self, record):
        with open(self.path, "w") as f:
            json.dump(record, f)

    @needs_mpl
    def test_writes_the_page_and_its_figures(self):
        self.write(RECORD)
        report, figures = cr.write_report(self.path, log=lambda m: None)
        self.assertEqual(report, os.path.join(self.dir, "calibration_report.html"))
        for f in figures:
            self.assertGreater(os.path.getsize(f), 1000, f)
        page = open(report, encoding="utf-8").read()
        for text in ("cam_00", "cam_01", "cam_02", "too few views: 2 frame sets",
                     "reprojection RMS 0.4 px", "charuco:11x9:20:15", "not calibrated: copied",
                     'class="bad"', 'class="warn"', "calibration_coverage.png"):
            self.assertIn(text, page)

    @needs_mpl
    def test_the_projector_section(self):
        record = copy.deepcopy(RECORD)
        record["projector"] = "calibrated from 2 projector-lit frame sets"
        record["projector_calibration"] = PROJECTOR
        self.write(record)
        report, _ = cr.write_report(self.path, log=lambda m: None)
        page = open(report, encoding="utf-8").read()
        for text in ("<h2>Projector</h2>", "2 of 3 projector-lit", "30000 (12 dropped",
                     "6024 points (40 dropped), RMS 0.52 rows", "σ centre</th>", "0.0070 mm",
                     "2001.20", "no room-lit frame set just before it", "/tmp/cal80/rig.yaml"):
            self.assertIn(text, page)
        # Without the edges: the centre's σ is across the stripes only.
        stripes_only = copy.deepcopy(record)
        pc = stripes_only["projector_calibration"]
        pc.update({"rows": False, "fy_fitted": False, "edge_points": 0,
                   "held": "the centre's position along the stripes (projector y), fy, cy"})
        self.write(stripes_only)
        report, _ = cr.write_report(self.path, log=lambda m: None)
        page = open(report, encoding="utf-8").read()
        self.assertIn("σ centre across the stripes", page)
        self.assertNotIn("the pattern&#x27;s edges</th>", page)
        self.assertIn("along the stripes (projector y)", page)
        self.write(RECORD)  # none: no section
        report, _ = cr.write_report(self.path, log=lambda m: None)
        self.assertNotIn("<h2>Projector</h2>", open(report, encoding="utf-8").read())

    def test_bad_records_name_the_field_and_write_nothing(self):
        cases = []
        missing = copy.deepcopy(RECORD)
        del missing["rms_px"]
        cases.append((missing, "rms_px: missing"))
        cam = copy.deepcopy(RECORD)
        del cam["cameras"][1]["views"]
        cases.append((cam, "cameras[1].views: missing"))
        grid = copy.deepcopy(RECORD)
        grid["cameras"][2]["coverage_map"] = [[1, 2, 3]]
        cases.append((grid, "cameras[2].coverage_map"))
        for record, message in cases:
            self.write(record)
            with self.assertRaises(cr.CalibrationReportError) as ctx:
                cr.write_report(self.path, log=lambda m: None)
            self.assertIn(message, str(ctx.exception))
            self.assertIn(self.path, str(ctx.exception))
            self.assertFalse(os.path.exists(os.path.join(self.dir, "calibration_report.html")))
        with open(self.path, "w") as f:
            f.write("{not json")
        with self.assertRaises(cr.CalibrationReportError) as ctx:
            cr.write_report(self.path, log=lambda m: None)
        self.assertIn("not JSON", str(ctx.exception))

    @needs_mpl
    def test_module_json_output_is_only_json(self):
        self.write(RECORD)
        env = dict(os.environ, PYTHONPATH=PACKAGE_ROOT)
        p = subprocess.run([sys.executable, "-m", "handscan.calibration_report", self.path,
                            "--json"], capture_output=True, text=True, env=env)
        self.assertEqual(p.returncode, 0, p.stderr)
        out = json.loads(p.stdout)
        self.assertEqual(out["report"], os.path.join(self.dir, "calibration_report.html"))
        self.assertEqual(len(out["figures"]), 3)
        bad = dict(RECORD)
        del bad["cameras"]
        self.write(bad)
        p = subprocess.run([sys.executable, "-m", "handscan.calibration_report", self.path],
                           capture_output=True, text=True, env=env)
        self.assertEqual(p.returncode, 1)
        self.assertIn("cameras: missing", p.stderr)
        self.assertEqual(p.stdout, "")


if __name__ == "__main__":
    unittest.main()
