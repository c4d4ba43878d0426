#!/usr/bin/python3
"""clients/python installs whole with Debian's pip into a venv (pyproject.toml), offline: the
package, its reports and readers import from the venv, not from the source tree."""
import os
import shutil
import subprocess
import sys
import tempfile
import unittest

SOURCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "clients", "python")


class PythonPackage(unittest.TestCase):
    def test_pip_installs_it_into_a_venv(self):
        with tempfile.TemporaryDirectory() as tmp:
            venv = os.path.join(tmp, "venv")
            r = subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", venv],
                               capture_output=True, text=True)
            if r.returncode != 0:
                self.skipTest("no venv here (python3-venv): " + r.stderr.strip()[-200:])
            # A copy: pip builds in the folder it installs from, and the checkout stays clean.
            src = os.path.join(tmp, "python")
            shutil.copytree(SOURCE, src, ignore=shutil.ignore_patterns("__pycache__", "tests"))
            py = os.path.join(venv, "bin", "python")
            r = subprocess.run([py, "-m", "pip", "install", "-q", "--no-build-isolation",
                                "--no-deps", "--no-index", src], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
            env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
            r = subprocess.run(
                [py, "-c", "import handscan, handscan.analysis_report, handscan.calibration_report;"
                           "print(handscan.__file__); print(handscan.open_session.__name__)"],
                capture_output=True, text=True, cwd=tmp, env=env)
            self.assertEqual(r.returncode, 0, r.stderr)
            where, name = r.stdout.split()
            self.assertTrue(where.startswith(venv), where)
            self.assertEqual(name, "open_session")


if __name__ == "__main__":
    unittest.main()
