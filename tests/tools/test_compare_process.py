#!/usr/bin/python3
"""compare_process.py (docs/calibration.md) on two summaries written here: every figure side by
side with its ratio, a figure missing from one named, a wrong command line refused."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

TOOL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "compare_process.py")


def run(*args):
    return subprocess.run([sys.executable, TOOL, *args], capture_output=True, text=True)


class CompareProcess(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()
        self.addCleanup(self.dir.cleanup)

    def write(self, name, doc):
        path = os.path.join(self.dir.name, name)
        with open(path, "w") as f:
            json.dump(doc, f)
        return path

    def test_ratios_of_the_figures_both_have(self):
        a = self.write("a.json", {"truth": {"marker_rms_mm": 0.2, "labels_correct": 100},
                                  "oneshot": {"truth": {"depth_rms_mm": 0.1}}})
        b = self.write("b.json", {"truth": {"marker_rms_mm": 0.3, "labels_correct": 100},
                                  "oneshot": {"truth": {"depth_rms_mm": 0.25}}})
        r = run(a, b)
        self.assertEqual(r.returncode, 0, r.stderr)
        rows = {line[:34].strip(): line[34:].split() for line in r.stdout.splitlines()[1:]}
        self.assertEqual(rows["marker RMS (mm)"], ["0.2", "0.3", "1.500"])
        self.assertEqual(rows["labels correct"], ["100", "100", "1.000"])
        self.assertEqual(rows["one-shot depth RMS (mm)"], ["0.1", "0.25", "2.500"])
        # A figure neither has is named with the file that lacks it, not invented.
        self.assertIn("marker max (mm)", rows)
        self.assertIn("a.json: truth.marker_max_mm missing", r.stdout)

    def test_a_wrong_command_line_is_refused(self):
        r = run(self.write("a.json", {}))
        self.assertEqual(r.returncode, 2)
        self.assertIn("compare_process.py TRUE.json ESTIMATED.json", r.stderr)


if __name__ == "__main__":
    unittest.main()
