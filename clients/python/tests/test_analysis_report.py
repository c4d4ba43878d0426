"""handscan.open_analysis and `python3 -m handscan.analysis_report` on a `handscan analyze`
output folder written by hand from the contract (3 segments x 50 points, 20 poses [5, 25), a
known deformation and known pose parameters). Needs no C++ tool; the report part needs
matplotlib (python3-matplotlib)."""

import importlib.util
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import unittest

from needs import NUMPY_MISSING, module_or_skip

np = module_or_skip("numpy", NUMPY_MISSING)
HAVE_MPL = importlib.util.find_spec("matplotlib") is not None

import handscan
from handscan import analysis as an
from handscan import analysis_figures as figs
from handscan import ply as plyio

needs_mpl = unittest.skipUnless(HAVE_MPL, "matplotlib missing (Debian: python3-matplotlib)")

SEGMENTS = ["T1", "T2", "T3"]
PER_SEGMENT = 50
P = PER_SEGMENT * len(SEGMENTS)
FIRST, END = 5, 25          # poses [5, 25)
N = END - FIRST
COLOUR_POSE = 11
CHOSEN = {"T1": 17, "T2": 73, "T3": 120}   # what figure 11 must pick (see make_deformation)
CSV_JOINT_ORDER = [2, 0, 1]                 # pose_params.csv names T3, T1, T2 in each pose
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(handscan.__file__)))


def make_deformation(rng):
    """(P, N) mm with NaN. T1: point 17 varies most and is always seen. T2: point 60 varies
    more but is seen in 5 poses only (< half), so point 73 (15 poses) is the one. T3: every
    point is seen in fewer than half the poses; point 120 most often (9), so it is the one
    even though point 130 (8 poses) varies more."""
    k = np.arange(N)
    d = 0.4 + 0.05 * rng.standard_normal((P, N))
    d = np.abs(d)
    d[:100][rng.random((100, N)) < 0.2] = np.nan            # T1, T2: ~16 of 20 poses
    d[17] = 1.5 + 1.5 * np.sin(k / 3.0)
    d[60] = np.nan
    d[60, :5] = [0.0, 10.0, 0.0, 10.0, 5.0]
    d[73] = 1.0 + 1.0 * np.cos(k / 2.0)
    d[73, [1, 4, 9, 12, 18]] = np.nan                       # 15 poses
    d[100:] = np.nan
    for p in range(100, 150):
        d[p, rng.choice(N, size=int(rng.integers(2, 9)), replace=False)] = 0.3  # 2..8 poses
    d[120] = np.nan
    d[120, :9] = 0.3 + 0.01 * np.arange(9)                  # 9 poses, small variance
    d[130] = np.nan
    d[130, :8] = [0, 4, 0, 4, 0, 4, 0, 4]                   # 8 poses, large variance
    return d.astype(np.float32)


def make_pose_params(rng):
    """(N, 3, 7). T2 moves along one direction of the PCA features only: a rotation about a
    fixed axis with t proportional to sin(angle / 2). T1 varies in 2-D, T3 has poses without a
    value."""
    v = np.full((N, 3, 7), np.nan)
    theta = np.radians(np.linspace(-40, 40, N))
    axis = np.array([0.6, 0.8, 0.0])
    s = np.sin(theta / 2)
    v[:, 1, 0] = np.cos(theta / 2)
    v[:, 1, 1:4] = s[:, None] * axis
    v[:, 1, 4:7] = s[:, None] * np.array([3.0, -2.0, 1.0])
    a, b = rng.uniform(-0.3, 0.3, N), rng.uniform(-0.3, 0.3, N)
    q = np.stack([np.ones(N), a, b, np.zeros(N)], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v[:, 0, :4] = q
    v[:, 0, 4:7] = rng.normal(0, 2, (N, 3))
    v[:, 2, :4] = q[::-1]
    v[:, 2, 4:7] = rng.normal(0, 1, (N, 3))
    v[[2, 7, 8], 2] = np.nan
    return v


def segment_points(i):
    """Points on a cylinder of radius 8 mm along x, 18 mm long: segment coordinates."""
    j = np.arange(PER_SEGMENT)
    ang = j * 2.399963  # golden angle
    x = (j + 0.5) / PER_SEGMENT * 18.0
    n = np.stack([np.zeros(PER_SEGMENT), np.cos(ang), np.sin(ang)], axis=1)
    xyz = np.stack([x, 8 * np.cos(ang), 8 * np.sin(ang)], axis=1)
    return xyz, n


def write_colour_ply(path, xyz, d):
    """pose_KKKK_colour.ply packed with struct, independently of handscan.ply."""
    head = ("ply\nformat binary_little_endian 1.0\ncomment written by hand\n"
            "element vertex %d\nproperty float x\nproperty float y\nproperty float z\n"
            "property float deformation_mm\nproperty uchar red\nproperty uchar green\n"
            "property uchar blue\nend_header\n" % len(xyz))
    with open(path, "wb") as f:
        f.write(head.encode("ascii"))
        for p, v in zip(xyz, d):
            if np.isfinite(v):
                t = min(v / 4.3, 1.0)
                rgb = (int(255 * t), 0, int(255 * (1 - t)))
            else:
                rgb = (128, 128, 128)
            f.write(struct.pack("<4f3B", p[0], p[1], p[2], v, *rgb))


def write_csv(path, header, rows):
    def cell(v):
        if v is None or (isinstance(v, float) and not np.isfinite(v)):
            return ""
        return repr(float(v)) if isinstance(v, (float, np.floating)) else str(v)
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join(cell(v) for v in r) + "\n")


def make_analysis(root, truth=True):
    """Writes a complete output folder into root; returns the known arrays."""
    rng = np.random.default_rng(13)
    os.makedirs(os.path.join(root, "segments"), exist_ok=True)
    d = make_deformation(rng)
    feature = np.where(np.isfinite(d), 1, 0).astype(np.uint8)
    feature[np.isfinite(d) & (rng.random(d.shape) < 0.1)] = 2 + 4
    params = make_pose_params(rng)
    np.save(os.path.join(root, "deformation.npy"), d)
    np.save(os.path.join(root, "deformation_feature.npy"), feature)

    names = np.repeat(SEGMENTS, PER_SEGMENT)
    pts, world = [], []
    for i, s in enumerate(SEGMENTS):
        xyz, n = segment_points(i)
        pts.append(np.concatenate([xyz, n], axis=1))
        world.append(xyz + np.array([20.0 * i, 0, 0]))
        faces = [[0, 1, 2], [1, 2, 3]] if s == "T1" else None
        plyio.write_ply(os.path.join(root, "segments", s + ".ply"), {
            "x": xyz[:, 0].astype(np.float32), "y": xyz[:, 1].astype(np.float32),
            "z": xyz[:, 2].astype(np.float32), "nx": n[:, 0].astype(np.float32),
            "ny": n[:, 1].astype(np.float32), "nz": n[:, 2].astype(np.float32),
            "support": np.full(PER_SEGMENT, 7, np.float32),
            "observed": np.ones(PER_SEGMENT, np.int32)}, faces=faces)
    pts = np.concatenate(pts)
    write_csv(os.path.join(root, "points.csv"), "point,segment,x,y,z,nx,ny,nz".split(","),
              [[p, names[p]] + list(pts[p]) for p in range(P)])
    write_colour_ply(os.path.join(root, "pose_%04d_colour.ply" % COLOUR_POSE),
                     np.concatenate(world), d[:, COLOUR_POSE - FIRST])

    count = np.isfinite(d).sum(axis=1)
    with np.errstate(all="ignore"):
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(d.astype(np.float64), axis=1)
            var = np.nanvar(d.astype(np.float64), axis=1)
    write_csv(os.path.join(root, "point_stats.csv"), "point,segment,mean_mm,var_mm2,count"
              .split(","), [[p, names[p], mean[p], var[p], count[p]] for p in range(P)])
    rows = []
    for k in range(N):
        for j in CSV_JOINT_ORDER:   # not the segment order: figure 11 sorts them back
            rows.append([FIRST + k, SEGMENTS[j]] + list(params[k, j]))
    write_csv(os.path.join(root, "pose_params.csv"), "pose,joint,qw,qx,qy,qz,tx,ty,tz"
              .split(","), rows)
    write_csv(os.path.join(root, "r2.csv"), "segment,joints,points,r2_cv,r2_mean_share"
              .split(","), [["T1", "T1 T2", 50, 0.61, 0.12], ["T2", "T2 T3", 50, 0.33, 0.05],
                            ["T3", "T3", 50, None, None]])
    summary = {
        "input": "/data/clips/synthetic", "from_truth": True, "poses": [FIRST, END],
        "pose_count": N, "radius_mm": 15.0, "colour_pose": COLOUR_POSE,
        "segments": [{"name": s, "points": PER_SEGMENT, "first_point": PER_SEGMENT * i,
                      "observed_share": 0.8 + 0.05 * i, "candidates": 4000 + i,
                      "carved": 3000 + i} for i, s in enumerate(SEGMENTS)],
        "deformation": {"values": int(count.sum()), "boundary_values": int((feature >= 4)
                                                                           .sum()),
                        "mean_mm": 0.61, "p95_mm": 2.2, "mean_mm_no_boundary": 0.55,
                        "p95_mm_no_boundary": 1.9},
        "r2": [{"segment": "T1", "joints": ["T1", "T2"], "points": 50, "r2_cv": 0.61,
                "r2_mean_share": 0.12}],
        "stages": [{"name": "carve", "seconds": 12.5}, {"name": "deformation",
                                                        "seconds": 30.25}],
    }
    if truth:
        # Shaped as handscan analyze writes it (evaluation/analysis_truth.cpp), but the
        # report must render whatever keys are there.
        summary["truth"] = {"segments": [{"segment": "T1", "rigid_p95_mm": 0.21,
                                          "correlation": 0.93,
                                          "signed": {"values": 2600, "mae_mm": 0.0625},
                                          "one_sided": {"points": 120, "values": 2400,
                                                        "correlation": 0.8125,
                                                        "mae_mm": 0.1875,
                                                        "paper_correlation": -0.25}},
                                         {"segment": "T2", "rigid_p95_mm": 0.34,
                                          "correlation": 0.88, "extra_key": 7}],
                            "rigid_p95_mm_worst_segment": 0.34, "clip": "/data/clip"}
    with open(os.path.join(root, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    return {"deformation": d, "feature": feature, "params": params, "points": pts,
            "count": count, "mean": mean, "var": var}


def run_report(folder, *extra):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([PACKAGE_ROOT] + [p for p in env.get(
        "PYTHONPATH", "").split(os.pathsep) if p])
    env["MPLCONFIGDIR"] = os.path.join(folder, ".mpl")  # no writes to $HOME's cache
    return subprocess.run([sys.executable, "-m", "handscan.analysis_report", folder] +
                          list(extra), capture_output=True, text=True, env=env, timeout=300)


def read_file(path, mode="r"):
    with open(path, mode) as f:
        return f.read()


def write_file(path, data):
    with open(path, "wb" if isinstance(data, bytes) else "w") as f:
        f.write(data)


def png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    if head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", head[16:24])


class Folder(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="handscan-analysis-")
        self.known = make_analysis(self.dir)

    def tearDown(self):
        if os.environ.get("HANDSCAN_KEEP_TMP") == "1":
            print("kept", self.dir, file=sys.stderr)
        else:
            shutil.rmtree(self.dir, ignore_errors=True)


class LoaderTest(Folder):
    def test_arrays_come_back_as_written(self):
        a = handscan.open_analysis(self.dir)
        self.assertEqual((a.first_pose, a.end_pose, a.pose_count), (FIRST, END, N))
        self.assertEqual(a.summary["colour_pose"], COLOUR_POSE)
        self.assertIsInstance(a.deformation, np.memmap)
        np.testing.assert_array_equal(a.deformation, self.known["deformation"])
        np.testing.assert_array_equal(a.feature, self.known["feature"])
        self.assertEqual(list(a.points["segment"][[0, 50, 149]]), ["T1", "T2", "T3"])
        np.testing.assert_allclose(np.stack([a.points[c] for c in ("x", "y", "z", "nx", "ny",
                                                                   "nz")], axis=1),
                                   self.known["points"], atol=1e-12)
        np.testing.assert_array_equal(a.point_stats["count"], self.known["count"])
        np.testing.assert_allclose(a.point_stats["var_mm2"], self.known["var"], rtol=1e-12)
        pp = a.pose_params
        self.assertEqual(pp.joints, ["T3", "T1", "T2"])        # as pose_params.csv names them
        self.assertEqual(pp.values.shape, (N, 3, 7))
        np.testing.assert_allclose(pp.values, self.known["params"][:, CSV_JOINT_ORDER],
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(pp.joint("T2"), self.known["params"][:, 1], rtol=1e-12)
        self.assertTrue(np.isnan(pp.joint("T3")[[2, 7, 8]]).all())
        np.testing.assert_array_equal(pp.poses, np.arange(FIRST, END))
        np.testing.assert_array_equal(a.segment_points("T2"), np.arange(50, 100))
        self.assertEqual([r["segment"] for r in a.r2], SEGMENTS)
        self.assertTrue(np.isnan(a.r2[2]["r2_cv"]))

    def test_segment_shapes(self):
        a = handscan.open_analysis(self.dir)
        t1 = a.segment_shape("T1")
        np.testing.assert_allclose(t1.xyz, self.known["points"][:50, :3], atol=1e-5)
        np.testing.assert_array_equal(t1.faces, [[0, 1, 2], [1, 2, 3]])
        self.assertEqual(t1.vertex["observed"].dtype, np.int32)
        self.assertIsNone(a.segment_shape("T2").faces)
        with self.assertRaises(KeyError):
            a.segment_shape("W")
        c = a.colour_shape()
        d = self.known["deformation"][:, COLOUR_POSE - FIRST]
        np.testing.assert_array_equal(np.isnan(c.vertex["deformation_mm"]), np.isnan(d))
        self.assertEqual(tuple(c.vertex[np.isnan(d)][0][["red", "green", "blue"]]),
                         (128, 128, 128))

    def test_a_wrong_shape_names_the_file(self):
        np.save(os.path.join(self.dir, "deformation.npy"), np.zeros((P, N + 1), np.float32))
        a = handscan.open_analysis(self.dir)
        with self.assertRaisesRegex(an.AnalysisError, r"deformation\.npy: shape: expected "
                                    r"\(150, 20\).*got '\(150, 21\)'"):
            a.deformation

    def test_rows_out_of_order_name_the_line(self):
        path = os.path.join(self.dir, "point_stats.csv")
        lines = read_file(path).splitlines()
        lines[3], lines[4] = lines[4], lines[3]
        write_file(path, "\n".join(lines) + "\n")
        with self.assertRaisesRegex(an.AnalysisError, r"point_stats\.csv: line 4: point: "
                                    r"expected 2"):
            handscan.open_analysis(self.dir).point_stats


class Figure11Test(Folder):
    def test_one_direction_is_one_component(self):
        a = handscan.open_analysis(self.dir)
        panels = {p["joint"]: p for p in figs.figure11_panels(a)}
        t2 = panels["T2"]
        self.assertEqual(len(t2["scores"]), N)
        self.assertGreater(t2["explained"][0], 0.999)
        self.assertLess(t2["explained"][1], 1e-3)
        # T1 moves in several directions: its first component is not everything.
        self.assertLess(panels["T1"]["explained"][0], 0.99)
        self.assertEqual(len(panels["T3"]["scores"]), N - 3)   # 3 poses without a value

    def test_chosen_point_is_the_highest_variance_seen_in_half_the_poses(self):
        a = handscan.open_analysis(self.dir)
        panels = figs.figure11_panels(a)
        self.assertEqual([p["joint"] for p in panels], SEGMENTS)  # segment order
        self.assertEqual({p["joint"]: p["point"] for p in panels}, CHOSEN)

    def test_features_in_degrees_and_mm(self):
        half = np.radians(10.0) / 2   # a 10° rotation about x, 2 mm along y
        f = an.pose_features(np.array([[np.cos(half), np.sin(half), 0, 0, 0, 2.0, 0]]))
        np.testing.assert_allclose(f[0], [10.0, 0, 0, 0, 2.0, 0], atol=0.02)  # 2·sin(5°) rad

    def test_pca_sign_and_rank(self):
        x = np.outer(np.linspace(-1, 1, 11), [1.0, -2.0, 0.5])
        scores, ex, axes = an.pca(x)
        np.testing.assert_allclose(ex, [1.0, 0.0], atol=1e-12)
        self.assertGreater(axes[0, np.argmax(np.abs(axes[0]))], 0)
        np.testing.assert_allclose(np.abs(scores[:, 0]), np.linalg.norm(x, axis=1), atol=1e-12)


class PlyTest(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp(prefix="handscan-ply-")

    def tearDown(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    def test_mixed_polygons_and_types(self):
        path = os.path.join(self.dir, "m.ply")
        head = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n"
                "property float y\nproperty float z\nproperty uchar red\nproperty int id\n"
                "element face 2\nproperty list uchar int vertex_indices\nend_header\n")
        body = b"".join(struct.pack("<3fBi", i, 2 * i, 3 * i, 10 * i, -i) for i in range(4))
        body += struct.pack("<B3i", 3, 0, 1, 2) + struct.pack("<B4i", 4, 0, 1, 2, 3)
        write_file(path, head.encode() + body)
        p = plyio.read_ply(path)
        np.testing.assert_array_equal(p.vertex["id"], [0, -1, -2, -3])
        np.testing.assert_array_equal(p.vertex["red"], [0, 10, 20, 30])
        self.assertEqual([list(f) for f in p.faces], [[0, 1, 2], [0, 1, 2, 3]])

    def test_truncated_and_ascii_files_are_refused(self):
        path = os.path.join(self.dir, "t.ply")
        plyio.write_ply(path, {"x": np.zeros(5, np.float32), "y": np.zeros(5, np.float32),
                               "z": np.zeros(5, np.float32)})
        data = read_file(path, "rb")
        write_file(path, data[:-6])
        with self.assertRaisesRegex(plyio.PlyError, r"t\.ply: element vertex: file ends"):
            plyio.read_ply(path)
        write_file(path, b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n")
        with self.assertRaisesRegex(plyio.PlyError, "binary_little_endian"):
            plyio.read_ply(path)

    def test_hostile_headers_and_bodies_are_refused_naming_the_file(self):
        path = os.path.join(self.dir, "h.ply")
        head = "ply\nformat binary_little_endian 1.0\n"
        xyz = "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        verts = b"\0" * 36
        cases = [
            ("a property twice", head + "element vertex 1\nproperty float x\nproperty float x\n"
             "end_header\n", b"\0" * 8, "element vertex: property x: listed twice"),
            ("an element twice", head + xyz + xyz + "end_header\n", verts * 2,
             "element vertex: listed twice"),
            ("a negative list length", head + xyz + "element face 1\nproperty list char int "
             "vertex_indices\nend_header\n", verts + struct.pack("<b", -3),
             "element face: row 0: vertex_indices: expected a list length >= 0 (got -3)"),
            ("a 4e9 list length", head + xyz + "element face 1\nproperty list uint int "
             "vertex_indices\nend_header\n", verts + struct.pack("<I", 2 ** 32 - 1) + b"\0" * 8,
             "element face: file ends in its first row"),
            ("a float list length", head + xyz + "element face 1\nproperty list float int "
             "vertex_indices\nend_header\n", verts + struct.pack("<f", 3.5),
             "element face: property vertex_indices: count type: expected an integer type "
             "(got 'float')"),
            ("10^20 faces", head + xyz + "element face 100000000000000000000\nproperty list "
             "uchar int vertex_indices\nend_header\n", verts + struct.pack("<B3i", 3, 0, 1, 2),
             "element face: file ends before row 13 of 100000000000000000000 (a row takes at "
             "least 1 bytes, 13 are left)"),
            ("10^14 rows of nothing", head + "element vertex 100000000000000\nend_header\n",
             b"", "element vertex: 100000000000000 rows but no property"),
            ("a negative vertex index", head + xyz + "element face 1\nproperty list uchar int "
             "vertex_indices\nend_header\n", verts + struct.pack("<B3i", 3, 0, 1, -1),
             "face refers to vertex -1 of 3"),
            ("float vertex indices", head + xyz + "element face 1\nproperty list uchar float "
             "vertex_indices\nend_header\n", verts + struct.pack("<B3f", 3, 0, 1, 2),
             "element face: property vertex_indices: expected integer indices (got float32)"),
            ("scalar vertex indices", head + xyz + "element face 1\nproperty int "
             "vertex_indices\nend_header\n", verts + struct.pack("<i", 1),
             "face element has no vertex_indices list"),
            ("a non-ASCII count", head + "element vertex \u00b2\nproperty float x\nend_header\n",
             b"", "element: expected 'element NAME COUNT'"),
        ]
        for what, header, body, message in cases:
            with self.subTest(what):
                write_file(path, header.encode("utf-8") + body)
                with self.assertRaises(plyio.PlyError) as e:
                    plyio.read_ply(path)
                self.assertEqual(str(e.exception)[:len(path) + 2 + len(message)],
                                 path + ": " + message)


@needs_mpl
class ReportTest(Folder):
    def test_report_writes_figures_and_page(self):
        r = run_report(self.dir, "--json")
        self.assertEqual(r.returncode, 0, r.stderr)
        out = json.loads(r.stdout)                       # stdout is only the JSON object
        self.assertEqual(out["report"], os.path.join(self.dir, "report.html"))
        self.assertEqual([os.path.basename(f) for f in out["figures"]],
                         ["fig9.png", "fig10.png", "fig11.png"])
        for f in out["figures"]:
            size = png_size(f)
            self.assertIsNotNone(size, f + " is not a PNG")
            self.assertGreaterEqual(min(size), 400, f)
            self.assertGreater(os.path.getsize(f), 30_000, f)
        with open(out["report"], encoding="utf-8") as f:
            page = f.read()
        for src in ("fig9.png", "fig10.png", "fig11.png"):
            self.assertIn('<img src="%s"' % src, page)
        self.assertNotIn("http", page.replace("http-equiv", ""))  # no external assets
        self.assertNotIn("<link", page)
        self.assertIn("rigid_p95_mm_worst_segment", page)  # the truth block, as tables
        self.assertIn("<th>extra_key</th>", page)  # a figure the report does not know, kept
        # One row per segment, named, with the one-sided comparison (— where a segment has none).
        self.assertIn("<th>r, one-sided</th>", page)
        self.assertRegex(page, r'<td class="l">T1</td>(<td>[^<]*</td>){5}<td>0\.062</td><td>120</td>'
                               r'<td>2\u2009400</td><td>0\.812</td><td>0\.188</td><td>-0\.250</td>')
        self.assertRegex(page, r'<td class="l">T2</td>.*?<td>—</td>')
        self.assertIn("T2 T3", page)                     # r2.csv
        self.assertIn("counted (also not boundary-nearest)", page)
        self.assertIn("the paper's rule", page)
        self.assertIn("42.75", page)                     # the stages' total
        self.assertIn("one-sided", page.lower())

    def test_without_truth_there_is_no_truth_block(self):
        make_analysis(self.dir, truth=False)
        r = run_report(self.dir)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(r.stdout.split()[0], os.path.join(self.dir, "report.html"))
        with open(os.path.join(self.dir, "report.html"), encoding="utf-8") as f:
            self.assertNotIn("Against the truth", f.read())


def npy_with_header(header, body=b""):
    """A .npy file (format 1.0) whose header dict is the text given."""
    h = header.encode("latin-1")
    h += b" " * (63 - (10 + len(h)) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + len(h).to_bytes(2, "little") + h + body


class HostileFolderTest(Folder):
    """Damaged output folders as a hostile user makes them: each file's problem is an
    AnalysisError (a ValueError) naming the file and the field, never MemoryError,
    RecursionError, OverflowError or a value wrapped round. Needs no matplotlib."""

    def path(self, name):
        return os.path.join(self.dir, name)

    def assert_error(self, get, name, message):
        with self.assertRaises(an.AnalysisError) as e:
            get()
        self.assertEqual(str(e.exception)[:len(self.path(name)) + 2 + len(message)],
                         self.path(name) + ": " + message)

    def edit_summary(self, **kw):
        s = json.loads(read_file(self.path("summary.json")))
        s.update(kw)
        write_file(self.path("summary.json"), json.dumps(s))

    def edit_cell(self, name, line, column, value):
        lines = read_file(self.path(name)).splitlines()
        cells = lines[line - 1].split(",")
        cells[column] = value
        lines[line - 1] = ",".join(cells)
        write_file(self.path(name), "\n".join(lines) + "\n")

    def test_a_trillion_poses_in_summary_json_are_refused(self):
        self.edit_summary(poses=[0, 10 ** 12], pose_count=10 ** 12)
        self.assert_error(lambda: an.open_analysis(self.dir), "summary.json",
                          "poses: expected [first, end] with end <= 2147483647 and at most "
                          "1000000 poses (got '[0, 1000000000000]')")

    def test_deeply_nested_summary_json_is_not_json(self):
        write_file(self.path("summary.json"), "[" * 100000)
        self.assert_error(lambda: an.open_analysis(self.dir), "summary.json",
                          "not JSON (nested too deeply)")

    def test_a_segment_name_that_leaves_the_folder_is_refused(self):
        for name in ("../../etc/passwd", "..", "a\0b"):
            with self.subTest(name):
                self.edit_summary(segments=[{"name": name, "points": P}])
                self.assert_error(lambda: an.open_analysis(self.dir), "summary.json",
                                  "segments[0].name: expected a new segment name (a file name: "
                                  "segments/NAME.ply)")

    def test_integers_past_2_to_53_are_refused_not_wrapped(self):
        a = an.open_analysis(self.dir)
        self.edit_cell("point_stats.csv", 4, 4, "99999999999999999999")
        self.assert_error(lambda: a.point_stats, "point_stats.csv",
                          "line 4: count: expected an integer (at most 2^53 in size) (got "
                          "'99999999999999999999')")
        self.edit_cell("points.csv", 4, 0, "1e300")
        self.assert_error(lambda: a.points, "points.csv", "line 4: point: expected an integer")
        self.edit_cell("pose_params.csv", 4, 0, "-99999999999999999999")
        self.assert_error(lambda: a.pose_params, "pose_params.csv",
                          "line 4: pose: expected an integer")

    def test_npy_headers_that_numpy_cannot_parse(self):
        a = an.open_analysis(self.dir)
        for what, data in (
                ("a 10^22 x 2 shape", npy_with_header(
                    "{'descr': '<f4', 'fortran_order': False, "
                    "'shape': (10000000000000000000000, 2), }")),
                ("a cut header", npy_with_header("{'descr': '<f4', 'fortran_")),
                ("a negative shape", npy_with_header(
                    "{'descr': '<f4', 'fortran_order': False, 'shape': (-1, 2), }")),
                ("a nested shape", npy_with_header(
                    "{'descr': '<f4', 'fortran_order': False, 'shape': " + "(" * 3000 +
                    ")" * 3000 + ", }"))):
            with self.subTest(what):
                write_file(self.path("deformation.npy"), data)
                a.__dict__.pop("deformation", None)
                self.assert_error(lambda: a.deformation, "deformation.npy", "not a .npy array")

    def test_files_that_are_folders(self):
        a = an.open_analysis(self.dir)
        for name, get in (("deformation.npy", lambda: a.deformation),
                          ("points.csv", lambda: a.points),
                          (os.path.join("segments", "T1.ply"), lambda: a.segment_shape("T1"))):
            with self.subTest(name):
                os.remove(self.path(name))
                os.makedirs(self.path(name))
                self.assert_error(get, name, "cannot read (Is a directory)")
        os.remove(self.path("summary.json"))
        os.makedirs(self.path("summary.json"))
        self.assert_error(lambda: an.open_analysis(self.dir), "summary.json",
                          "cannot read (Is a directory)")


class BadInputTest(Folder):
    """Bad folders: exit 1, one message naming the file, no traceback, nothing written.
    They fail before matplotlib is imported, so these run without it."""

    def check_fails(self, pattern):
        r = run_report(self.dir, "--json")
        self.assertEqual(r.returncode, 1, r.stderr)
        self.assertNotIn("Traceback", r.stderr)
        self.assertRegex(r.stderr, pattern)
        self.assertEqual(r.stdout, "")
        self.assertFalse(os.path.exists(os.path.join(self.dir, "report.html")))
        self.assertFalse(os.path.exists(os.path.join(self.dir, "fig9.png")))
        return r.stderr

    def test_deformation_of_the_wrong_shape(self):
        np.save(os.path.join(self.dir, "deformation.npy"), np.zeros((P - 1, N), np.float32))
        self.check_fails(r"deformation\.npy: shape: expected \(150, 20\).*point_stats\.csv"
                         r".*\(got '\(149, 20\)'\)")

    def test_missing_file(self):
        os.remove(os.path.join(self.dir, "point_stats.csv"))
        self.check_fails(r"point_stats\.csv: missing")

    def test_missing_colour_ply(self):
        os.remove(os.path.join(self.dir, "pose_%04d_colour.ply" % COLOUR_POSE))
        self.check_fails(r"pose_0011_colour\.ply: missing")

    def test_not_a_number(self):
        path = os.path.join(self.dir, "pose_params.csv")
        lines = read_file(path).splitlines()
        cells = lines[5].split(",")
        cells[6] = "abc"
        lines[5] = ",".join(cells)
        write_file(path, "\n".join(lines) + "\n")
        self.check_fails(r"pose_params\.csv: line 6: tx: expected a number \(got 'abc'\)")

    def test_bad_summary(self):
        path = os.path.join(self.dir, "summary.json")
        s = json.loads(read_file(path))
        s["colour_pose"] = 99
        write_file(path, json.dumps(s))
        self.check_fails(r"summary\.json: colour_pose: expected a pose in \[5, 25\) "
                         r"\(got '99'\)")

    def test_not_a_folder(self):
        shutil.rmtree(self.dir)
        self.check_fails(r"not a folder")


if __name__ == "__main__":
    unittest.main()
