"""The output folder of ``handscan analyze`` (docs: the analysis outputs contract) for numpy users.

    a = handscan.open_analysis("/tmp/analysis")
    a.summary                     # summary.json as a dict (checked: poses, segments, colour_pose)
    a.pose_numbers                # the poses [A, B) as an int array: column k of the arrays is
                                  #   pose A + k
    a.points                      # points.csv: structured array point segment x y z nx ny nz
    a.point_stats                 # point_stats.csv: point segment mean_mm var_mm2 count
                                  #   (NaN mean/var where count is 0)
    a.deformation                 # deformation.npy, (P, N) float32 mm, NaN = no value; np.memmap
    a.feature                     # deformation_feature.npy, (P, N) uint8: 0 none, 1 face,
                                  #   2 edge, 3 vertex, +4 on the observed mesh's boundary
    a.signed_deformation          # deformation_signed.npy, the same values signed (+ outside
                                  #   the shape); None in a folder written before it was kept
    a.one_sided                   # deformation_one_sided.npy: each counted signed value less
                                  #   the point's smallest, NaN where not counted; or None
    a.pose_params.values          # (N, J, 7) float64: qw qx qy qz tx ty tz (mm), NaN = no value
    a.pose_params.joints          # the J joint names (each named by its child segment)
    a.r2                          # r2.csv rows as dicts
    a.segment_points("T2")        # the global point indices of segment T2 (from points.csv)
    a.segment_shape("T2")         # segments/T2.ply as a handscan.ply.Ply (segment mm)
    a.colour_shape()              # pose_KKKK_colour.ply (world mm) for summary's colour_pose

Every file is read when first asked for and checked against summary.json: row counts and point
indices, each segment's rows, the arrays' shapes (P points x N poses). A file that does not match
raises AnalysisError (a ValueError) as "FILE: FIELD: expected X (got 'Y')".

The numpy helpers used by figure 11 (``pose_features``, ``pca``, ``representative_point``) are
here too, so that they can be used without matplotlib.
"""

import csv
import json
import os
from functools import cached_property
from typing import NamedTuple

import numpy as np

from . import ply as plyio

POSE_COLUMNS = ("qw", "qx", "qy", "qz", "tx", "ty", "tz")
INT_LIMIT = 2 ** 53       # the largest integer a CSV cell (read as a double) holds exactly
POSE_LIMIT = 2 ** 31 - 1  # pose numbers are ints in handscan analyze (pose_%04d)
POSE_COUNT_LIMIT = 10 ** 6  # 28 h at 10 Hz; the (poses, joints, 7) arrays are made whole


class AnalysisError(ValueError):
    pass


class PoseParams(NamedTuple):
    values: np.ndarray   # (N, J, 7) float64, POSE_COLUMNS, NaN where the joint has no value
    joints: list         # J names, in the order pose_params.csv first names them
    poses: np.ndarray    # (N,) the pose numbers of the first axis

    def joint(self, name):
        """(N, 7) parameters of one joint."""
        try:
            return self.values[:, self.joints.index(name)]
        except ValueError:
            raise KeyError("no joint %r (joints: %s)" % (name, " ".join(self.joints))) from None


def _bad(path, field, expected, got):
    return AnalysisError("%s: %s: expected %s (got '%s')" % (path, field, expected, got))


def _is_int(v):
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def read_csv(path, columns):
    """{column: array} of a CSV file with a header. columns: {name: "int" | "float" | "str"};
    empty float cells become NaN, empty int cells are an error. Extra columns are ignored."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise AnalysisError("%s: missing" % path) from None
    except OSError as e:
        raise AnalysisError("%s: cannot read (%s)" % (path, e.strerror or e)) from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise AnalysisError("%s: not a CSV text file (%s)" % (path, e)) from None
    if not rows:
        raise AnalysisError("%s: empty (expected a header %s)" % (path, ",".join(columns)))
    header = [h.strip() for h in rows[0]]
    missing = [c for c in columns if c not in header]
    if missing:
        raise _bad(path, "header", "columns %s" % ",".join(columns), ",".join(header))
    body = [r for r in rows[1:] if r]
    short = next((i for i, r in enumerate(body) if len(r) < len(header)), None)
    if short is not None:
        raise _bad(path, "line %d" % (short + 2), "%d cells" % len(header),
                   ",".join(body[short]))
    out = {}
    for col, kind in columns.items():
        j = header.index(col)
        cells = np.array([r[j].strip() for r in body], dtype=str)
        if kind == "str":
            out[col] = cells
            continue
        empty = cells == ""
        if kind == "int" and empty.any():
            i = int(np.flatnonzero(empty)[0])
            raise _bad(path, "line %d: %s" % (i + 2, col), "an integer", "")
        filled = np.where(empty, "nan", cells)
        try:
            v = filled.astype(np.float64)
        except ValueError:
            i = next(i for i, c in enumerate(filled) if not _parses(c))
            raise _bad(path, "line %d: %s" % (i + 2, col), "a number", cells[i]) from None
        if kind == "int":
            # Past 2^53 a double no longer holds every integer: such a cell is refused rather
            # than read as a neighbour (or wrapped round by int64).
            wrong = ~np.isfinite(v) | (v != np.round(v)) | (np.abs(v) > INT_LIMIT)
            if wrong.any():
                i = int(np.flatnonzero(wrong)[0])
                raise _bad(path, "line %d: %s" % (i + 2, col),
                           "an integer (at most 2^53 in size)", cells[i])
            v = v.astype(np.int64)
        out[col] = v
    return out


def _parses(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def _structured(cols, spec):
    n = len(next(iter(cols.values())))
    dt = []
    for c, kind in spec.items():
        if kind == "str":
            dt.append((c, "U%d" % max(1, max((len(s) for s in cols[c]), default=1))))
        else:
            dt.append((c, np.int64 if kind == "int" else np.float64))
    a = np.empty(n, dt)
    for c in spec:
        a[c] = cols[c]
    return a


def _load_npy(path):
    try:
        with open(path, "rb") as f:
            magic = f.read(6)
    except FileNotFoundError:
        raise AnalysisError("%s: missing" % path) from None
    except OSError as e:
        raise AnalysisError("%s: cannot read (%s)" % (path, e.strerror or e)) from None
    if magic != b"\x93NUMPY":
        raise AnalysisError("%s: not a .npy file (no \\x93NUMPY magic)" % path)
    try:
        return np.load(path, mmap_mode="r", allow_pickle=False)
    except OSError as e:
        raise AnalysisError("%s: cannot read (%s)" % (path, e.strerror or e)) from None
    except Exception as e:  # noqa: BLE001 - numpy's header parser raises ValueError,
        # OverflowError (a huge shape), tokenize.TokenError (a cut header), RecursionError
        raise AnalysisError("%s: not a .npy array (%s: %s)"
                            % (path, type(e).__name__, e)) from None


class Analysis:
    """One ``handscan analyze`` output folder. \\context Not thread-safe (lazy attributes)."""

    def __init__(self, path):
        self.path = os.path.abspath(os.fspath(path))
        if not os.path.isdir(self.path):
            raise AnalysisError("%s: not a folder" % self.path)
        self.summary = self._read_summary()
        self.first_pose, self.end_pose = self.summary["poses"]
        self.pose_count = self.end_pose - self.first_pose
        self.pose_numbers = np.arange(self.first_pose, self.end_pose)
        self.segments = self.summary["segments"]
        self.segment_names = [s["name"] for s in self.segments]
        self.point_count = sum(s["points"] for s in self.segments)
        self._colour = None

    def file(self, name):
        return os.path.join(self.path, name)

    def _read_summary(self):
        path = self.file("summary.json")
        try:
            with open(path, "rb") as f:
                s = json.loads(f.read())
        except FileNotFoundError:
            raise AnalysisError("%s: missing (not a handscan analyze output folder?)"
                                % path) from None
        except OSError as e:
            raise AnalysisError("%s: cannot read (%s)" % (path, e.strerror or e)) from None
        except ValueError as e:  # UnicodeDecodeError too
            raise AnalysisError("%s: not JSON (%s)" % (path, e)) from None
        except RecursionError:
            raise AnalysisError("%s: not JSON (nested too deeply)" % path) from None
        if not isinstance(s, dict):
            raise _bad(path, "top level", "an object", type(s).__name__)
        p = s.get("poses")
        if not (isinstance(p, list) and len(p) == 2 and all(_is_int(v) for v in p)
                and p[1] > p[0] >= 0):
            raise _bad(path, "poses", "[first, end] with end > first >= 0", json.dumps(p)[:80])
        if p[1] > POSE_LIMIT or p[1] - p[0] > POSE_COUNT_LIMIT:
            raise _bad(path, "poses", "[first, end] with end <= %d and at most %d poses"
                       % (POSE_LIMIT, POSE_COUNT_LIMIT), json.dumps(p))
        if "pose_count" in s and s["pose_count"] != p[1] - p[0]:
            raise _bad(path, "pose_count", "%d (end - first of poses)" % (p[1] - p[0]),
                       json.dumps(s["pose_count"]))
        k = s.get("colour_pose")
        if not (_is_int(k) and p[0] <= k < p[1]):
            raise _bad(path, "colour_pose", "a pose in [%d, %d)" % tuple(p), json.dumps(k))
        if "radius_mm" in s and not _is_number(s["radius_mm"]):
            raise _bad(path, "radius_mm", "a number (mm)", json.dumps(s["radius_mm"]))
        segs = s.get("segments")
        if not (isinstance(segs, list) and segs):
            raise _bad(path, "segments", "a non-empty list", json.dumps(segs)[:80])
        first, names = 0, set()
        for i, g in enumerate(segs):
            field = "segments[%d]" % i
            if not isinstance(g, dict):
                raise _bad(path, field, "an object", json.dumps(g)[:80])
            name = g.get("name")
            if not (isinstance(name, str) and name not in ("", ".", "..") and "/" not in name
                    and "\0" not in name) or name in names:
                raise _bad(path, field + ".name", "a new segment name (a file name: "
                           "segments/NAME.ply)", json.dumps(name)[:80])
            names.add(g["name"])
            if not (_is_int(g.get("points")) and 0 <= g["points"] <= INT_LIMIT):
                raise _bad(path, field + ".points", "a count >= 0",
                           json.dumps(g.get("points"))[:80])
            if "first_point" in g and g["first_point"] != first:
                raise _bad(path, field + ".first_point",
                           "%d (the points of the segments before)" % first,
                           json.dumps(g["first_point"]))
            first += g["points"]
        return s

    def _check_rows(self, path, cols):
        """point column == 0..P-1 and each segment's rows where summary.json puts them."""
        n, P = len(cols["point"]), self.point_count
        if n != P:
            raise _bad(path, "rows", "%d (the points of summary.json's segments)" % P, n)
        wrong = np.flatnonzero(cols["point"] != np.arange(P))
        if len(wrong):
            i = int(wrong[0])
            raise _bad(path, "line %d: point" % (i + 2), "%d (points in index order)" % i,
                       cols["point"][i])
        first = 0
        for g in self.segments:
            seg = cols["segment"][first:first + g["points"]]
            off = np.flatnonzero(seg != g["name"])
            if len(off):
                i = first + int(off[0])
                raise _bad(path, "line %d: segment" % (i + 2),
                           "%s (points %d..%d per summary.json)"
                           % (g["name"], first, first + g["points"] - 1), seg[off[0]])
            first += g["points"]

    @cached_property
    def points(self):
        spec = {"point": "int", "segment": "str", "x": "float", "y": "float", "z": "float",
                "nx": "float", "ny": "float", "nz": "float"}
        path = self.file("points.csv")
        cols = read_csv(path, spec)
        self._check_rows(path, cols)
        return _structured(cols, spec)

    @cached_property
    def point_stats(self):
        spec = {"point": "int", "segment": "str", "mean_mm": "float", "var_mm2": "float",
                "count": "int"}
        path = self.file("point_stats.csv")
        cols = read_csv(path, spec)
        self._check_rows(path, cols)
        bad = np.flatnonzero((cols["count"] < 0) | (cols["count"] > self.pose_count))
        if len(bad):
            i = int(bad[0])
            raise _bad(path, "line %d: count" % (i + 2), "0..%d poses" % self.pose_count,
                       cols["count"][i])
        return _structured(cols, spec)

    def _array(self, name, kinds, what):
        path = self.file(name)
        a = _load_npy(path)
        want = (self.point_count, self.pose_count)
        if a.shape != want:
            raise _bad(path, "shape", "(%d, %d) (%d points as in summary.json and "
                       "point_stats.csv x %d poses [%d, %d))"
                       % (want + want + (self.first_pose, self.end_pose)), a.shape)
        if a.dtype.kind not in kinds:
            raise _bad(path, "dtype", what, a.dtype)
        return a

    @cached_property
    def deformation(self):
        return self._array("deformation.npy", "f", "float32 (mm)")

    @cached_property
    def feature(self):
        return self._array("deformation_feature.npy", "u", "uint8")

    def _optional_array(self, name):
        if not os.path.exists(os.path.join(self.path, name)):
            return None
        return self._array(name, "f", "float32 (mm)")

    @cached_property
    def signed_deformation(self):
        return self._optional_array("deformation_signed.npy")

    @cached_property
    def one_sided(self):
        return self._optional_array("deformation_one_sided.npy")

    def counted(self, point):
        """Point `point`'s deformation over the poses, NaN except for the values the statistics
        count: the paper's rule gave one, the point faces the camera that observed its nearest
        triangle (feature bit 8 clear) and that nearest point is not on the observed mesh's
        boundary (bit 4 clear). docs/analysis.md."""
        d = np.asarray(self.deformation[point], np.float64)
        f = np.asarray(self.feature[point])
        return np.where((f & 12) == 0, d, np.nan)

    @cached_property
    def pose_params(self):
        spec = {"pose": "int", "joint": "str"}
        spec.update({c: "float" for c in POSE_COLUMNS})
        path = self.file("pose_params.csv")
        cols = read_csv(path, spec)
        pose = cols["pose"]
        out = np.flatnonzero((pose < self.first_pose) | (pose >= self.end_pose))
        if len(out):
            i = int(out[0])
            raise _bad(path, "line %d: pose" % (i + 2), "a pose in [%d, %d) (summary.json)"
                       % (self.first_pose, self.end_pose), pose[i])
        joints, index = [], {}
        for i, j in enumerate(cols["joint"]):
            if j == "":
                raise _bad(path, "line %d: joint" % (i + 2), "a joint name", "")
            if j not in index:
                index[j] = len(joints)
                joints.append(str(j))
        ji = np.array([index[j] for j in cols["joint"]], dtype=np.int64)
        k = pose - self.first_pose
        key = k * max(len(joints), 1) + ji
        uniq, first = np.unique(key, return_index=True)
        if len(uniq) != len(key):
            seen = np.zeros(len(key), bool)
            seen[first] = True
            i = int(np.flatnonzero(~seen)[0])
            raise AnalysisError("%s: line %d: a second row for pose %d, joint %s"
                                % (path, i + 2, pose[i], cols["joint"][i]))
        values = np.full((self.pose_count, len(joints), 7), np.nan)
        values[k, ji] = np.stack([cols[c] for c in POSE_COLUMNS], axis=1)
        return PoseParams(values, joints, self.pose_numbers)

    @cached_property
    def r2(self):
        spec = {"segment": "str", "joints": "str", "points": "int", "r2_cv": "float",
                "r2_mean_share": "float"}
        cols = read_csv(self.file("r2.csv"), spec)
        return [{c: (cols[c][i].item() if hasattr(cols[c][i], "item") else cols[c][i])
                 for c in spec} for i in range(len(cols["segment"]))]

    def segment_points(self, name):
        """Global point indices of a segment (from points.csv's segment column)."""
        if name not in self.segment_names:
            raise KeyError("no segment %r (segments: %s)" % (name, " ".join(self.segment_names)))
        return np.flatnonzero(self.points["segment"] == name)

    def segment_shape(self, name):
        """segments/<name>.ply: the segment's shape in segment coordinates (mm)."""
        if name not in self.segment_names:
            raise KeyError("no segment %r (segments: %s)" % (name, " ".join(self.segment_names)))
        return self._ply(os.path.join("segments", name + ".ply"), ("x", "y", "z"))

    def colour_ply_name(self):
        return "pose_%04d_colour.ply" % self.summary["colour_pose"]

    def colour_shape(self):
        """pose_KKKK_colour.ply (K = summary.json colour_pose): world mm, deformation_mm.
        Read once, then kept."""
        if self._colour is None:
            self._colour = self._ply(self.colour_ply_name(), ("x", "y", "z"))
        return self._colour

    def _ply(self, name, need):
        path = self.file(name)
        if not os.path.exists(path):
            raise AnalysisError("%s: missing" % path)
        try:
            p = plyio.read_ply(path)
        except plyio.PlyError as e:
            raise AnalysisError(str(e)) from None
        have = p.vertex.dtype.names or ()
        lacking = [n for n in need if n not in have]
        if lacking:
            raise _bad(path, "vertex properties", " ".join(need), " ".join(have))
        return p

    def __repr__(self):
        return "<Analysis %s: %d points, %d segments, poses [%d, %d)>" % (
            self.path, self.point_count, len(self.segments), self.first_pose, self.end_pose)


def open_analysis(path):
    """Opens a ``handscan analyze`` output folder; raises AnalysisError on a bad summary.json."""
    return Analysis(path)


# --- figure 11's numbers ----------------------------------------------------------------------

DEG_PER_RAD = 180.0 / np.pi


def pose_features(params):
    """(N, 7) qw qx qy qz tx ty tz -> (N, 6): 2·(qx, qy, qz)·180/π (degrees: for a small
    rotation, the angle about each axis) and tx ty tz (mm), so that 1° and 1 mm weigh the same;
    qw is dropped (with w >= 0 it is fixed by the other three)."""
    p = np.asarray(params, np.float64)
    return np.concatenate([2.0 * p[:, 1:4] * DEG_PER_RAD, p[:, 4:7]], axis=1)


def pca(x, k=2):
    """Principal components of the rows of x (centred, not scaled). Returns (scores (n, k),
    explained (k,) share of the total variance, axes (k, d)). Missing components (rank < k)
    come back as zeros; explained is NaN when x has no variance."""
    x = np.asarray(x, np.float64)
    n, d = x.shape
    scores, explained, axes = np.zeros((n, k)), np.full(k, np.nan), np.zeros((k, d))
    if n == 0:
        return scores, explained, axes
    c = x - x.mean(axis=0)
    _, s, vt = np.linalg.svd(c, full_matrices=False)
    var = s ** 2
    total = var.sum()
    m = min(k, len(s))
    axes[:m] = vt[:m]
    # A sign that does not depend on the SVD: the largest loading of each axis is positive.
    for i in range(m):
        if axes[i, np.argmax(np.abs(axes[i]))] < 0:
            axes[i] = -axes[i]
    scores[:, :m] = c @ axes[:m].T
    if total > 0:
        explained[:] = 0.0
        explained[:m] = var[:m] / total
    return scores, explained, axes


def representative_point(count, var, indices, pose_count):
    """Figure 11's point of a segment: among `indices`, the largest variance of those seen in at
    least half the poses; else the most often seen (ties: the larger variance). None when no
    point of the segment has a value."""
    indices = np.asarray(indices, np.int64)
    if len(indices) == 0:
        return None
    c, v = np.asarray(count)[indices], np.asarray(var, np.float64)[indices]
    v = np.where(np.isfinite(v), v, -np.inf)
    often = c * 2 >= pose_count
    if np.any(often & (c > 0)):
        i = np.flatnonzero(often & (c > 0))
        return int(indices[i[np.argmax(v[i])]])
    if c.max() <= 0:
        return None
    i = np.flatnonzero(c == c.max())
    return int(indices[i[np.argmax(v[i])]])
