"""A simulated clip (``handscan sim generate``, docs/sim.md) opened from Python.

    clip = handscan.open_clip("/tmp/clip")
    clip.poses, clip.cameras           # number of poses, camera names (cam_00, ...)
    img = clip.frame(3, "cam_07")      # the rendered view: H x W uint8 (BayerRG8) or H x W x 3
    rig = clip.rig()                   # rig.yaml: {"cameras": [{name, role, width, height,
                                       #   K, dist, R, t (numpy)}], "projector": {...}}
    z = clip.depth(3, "cam_01")        # scanner cameras: float32 H x W, mm, NaN = no surface

frame() needs Pillow (python3-pil), rig() PyYAML (python3-yaml); both are imported only there.

A file that is there but cannot be used (not UTF-8, not YAML, a field missing or of the wrong
type or shape, a cut PNG or .npy) raises ValueError("FILE: FIELD: expected X (got 'Y')"); a
missing file raises FileNotFoundError naming it. rig() checks what loadRig (C++:
core/calibration.cpp) checks of the layout: cameras (non-empty, distinct names,
role scanner or marker) and the projector, each with width, height > 0 and finite K 3x3, dist
5, R 3x3, t 3.
"""

import os
import re
import struct
import zlib

import numpy as np

# cv::FileStorage depth codes -> numpy; a leading count is the channels ("3d").
OPENCV_DEPTHS = {"u": np.uint8, "c": np.int8, "w": np.uint16, "s": np.int16, "i": np.int32,
                 "f": np.float32, "d": np.float64}
ROLES = ("scanner", "marker")


def _show(v, limit=80):
    """A value as it goes between the quotes of "(got '...')"."""
    if isinstance(v, np.ndarray):
        return "a %s matrix" % "x".join(str(n) for n in v.shape)
    text = v if isinstance(v, str) else repr(v)
    return text if len(text) <= limit else text[:limit] + "..."


def _bad(path, field, expected, got):
    return ValueError("%s: %s: expected %s (got '%s')" % (path, field, expected, _show(got)))


class Clip:
    def __init__(self, path):
        self.path = os.path.abspath(os.fspath(path))
        frames = os.path.join(self.path, "frames")
        if not os.path.isdir(frames):
            raise ValueError("%s: not a clip (no frames/ folder)" % self.path)
        try:
            poses = sorted(d for d in os.listdir(frames) if re.fullmatch(r"pose_\d{4}", d))
            if not poses:
                raise ValueError("%s: clip has no poses" % frames)
            first = os.path.join(frames, poses[0])
            names = os.listdir(first)
        except NotADirectoryError:
            raise ValueError("%s: expected a folder of PNG frames (got a file)" % first) \
                from None
        except OSError as e:
            raise ValueError("%s: cannot read (%s)" % (e.filename or frames,
                                                       e.strerror or e)) from None
        self.poses = len(poses)
        self.cameras = sorted(f[:-4] for f in names
                              if f.endswith(".png") and not f.endswith("_unlit.png"))

    def frame_path(self, pose, camera, unlit=False):
        return os.path.join(self.path, "frames", "pose_%04d" % pose,
                            "%s%s.png" % (camera, "_unlit" if unlit else ""))

    def frame(self, pose, camera, unlit=False):
        """The view as the sim cameras serve it: BayerRG8 H x W (R at (0, 0)) or RGB8 H x W x 3."""
        return read_png(self.frame_path(pose, camera, unlit))

    def depth(self, pose, camera):
        """truth/depth/pose_NNNN/<camera>.npy: float32 H x W, mm, NaN = no surface."""
        return read_depth(os.path.join(self.path, "truth", "depth", "pose_%04d" % pose,
                                       camera + ".npy"))

    def rig(self):
        """rig.yaml (cv::FileStorage YAML) as plain data; opencv-matrix nodes become arrays.
        Raises ValueError("CLIP/rig.yaml: cam_03: K: ...") on a bad file."""
        path = os.path.join(self.path, "rig.yaml")
        return check_rig(read_opencv_yaml(path), path)


def read_png(path):
    """An 8-bit grey or RGB PNG as an array; ValueError naming the file when it cannot be
    decoded, FileNotFoundError when it is not there."""
    from PIL import Image
    try:
        with Image.open(path) as im:
            if im.mode not in ("L", "RGB"):
                raise ValueError("%s: mode: expected an 8-bit grey or RGB PNG (got '%s')"
                                 % (path, im.mode))
            return np.asarray(im)
    except FileNotFoundError:
        raise
    except ValueError as e:
        if str(e).startswith(path + ": "):
            raise
        raise ValueError("%s: not a readable PNG (%s)" % (path, e)) from None
    except (OSError, SyntaxError, EOFError, struct.error, zlib.error, MemoryError,
            Image.DecompressionBombError) as e:
        # Pillow's errors for cut or garbled files: "image file is truncated", "broken PNG
        # file" (SyntaxError), "cannot identify image file" (OSError), CRC errors.
        raise ValueError("%s: not a readable PNG (%s)" % (path, e or type(e).__name__)) \
            from None


def read_depth(path):
    """A depth map (.npy, float H x W); ValueError naming the file when it is not one."""
    try:
        with open(path, "rb") as f:
            magic = f.read(6)
    except FileNotFoundError:
        raise
    except OSError as e:
        raise ValueError("%s: cannot read (%s)" % (path, e.strerror or e)) from None
    if magic != b"\x93NUMPY":
        raise _bad(path, "magic", "a .npy file (\\x93NUMPY)", magic.decode("latin-1"))
    try:
        a = np.array(np.load(path, mmap_mode="r", allow_pickle=False))  # a copy: no map kept
    except OSError as e:
        raise ValueError("%s: cannot read (%s)" % (path, e.strerror or e)) from None
    except Exception as e:  # noqa: BLE001 - numpy's header parser raises ValueError,
        # OverflowError (a huge shape), tokenize.TokenError (a cut header), RecursionError
        raise ValueError("%s: not a .npy array (%s: %s)" % (path, type(e).__name__, e)) \
            from None
    if a.ndim != 2 or a.dtype.kind != "f":
        raise _bad(path, "array", "float H x W (mm)", "%s %s" % (a.dtype, a.shape))
    return a


class _Matrix:
    """An !!opencv-matrix node as parsed, checked once its place in the file is known."""
    __slots__ = ("fields", "line")

    def __init__(self, fields, line):
        self.fields, self.line = fields, line


def read_opencv_yaml(path):
    """A cv::FileStorage YAML file as dicts and lists, !!opencv-matrix nodes as numpy arrays.

    Raises FileNotFoundError when the file is missing and ValueError("FILE: FIELD: ...") when
    it is not UTF-8, not YAML, not a mapping, or a matrix lacks rows, cols, dt or data or has
    data that does not fill rows x cols (x channels) numbers of its type.
    """
    import yaml

    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except FileNotFoundError:
        raise
    except OSError as e:
        raise ValueError("%s: cannot read (%s)" % (path, e.strerror or e)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        raise ValueError("%s: line %d: expected UTF-8 text (got byte 0x%02x at offset %d)"
                         % (path, line, raw[e.start], e.start)) from None
    text = text.lstrip("\ufeff")
    if text.startswith("%YAML:"):  # OpenCV's directive is not valid YAML 1.1
        text = "\n" + text.partition("\n")[2]  # keeps the line numbers

    class Loader(yaml.SafeLoader):
        pass

    def matrix(loader, node):
        if not isinstance(node, yaml.MappingNode):
            return _Matrix(None, node.start_mark.line + 1)
        return _Matrix(loader.construct_mapping(node, deep=True), node.start_mark.line + 1)

    Loader.add_constructor("tag:yaml.org,2002:opencv-matrix", matrix)
    try:
        doc = yaml.load(text, Loader=Loader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        why = " ".join(str(x) for x in (getattr(e, "context", None),
                                        getattr(e, "problem", None)) if x) or str(e)
        raise ValueError("%s: %snot YAML: %s" % (
            path, "line %d: " % (mark.line + 1) if mark else "", why)) from None
    except RecursionError:
        raise ValueError("%s: not YAML: nested too deeply" % path) from None
    except (ValueError, TypeError, OverflowError) as e:  # an explicit tag on a bad scalar
        raise ValueError("%s: not YAML: %s" % (path, e)) from None
    if doc is None:
        raise ValueError("%s: empty (expected a cv::FileStorage YAML mapping)" % path)
    if not isinstance(doc, dict):
        raise _bad(path, "top level", "a mapping", doc)
    return _resolve(doc, path, [], {})


def _label(fields):
    return ": ".join(fields) if fields else "top level"


def _resolve(v, path, fields, done):
    """v with its _Matrix nodes made arrays; `fields` names where v is in the file. Aliased
    (and self-referencing) nodes are resolved once and stay shared."""
    if id(v) in done:
        return done[id(v)]
    if isinstance(v, _Matrix):
        out = _to_array(v, path, _label(fields))
    elif isinstance(v, dict):
        out = done[id(v)] = {}
        for k, x in v.items():
            out[k] = _resolve(x, path, fields + [str(k)], done)
    elif isinstance(v, list):
        out = done[id(v)] = []
        for i, x in enumerate(v):
            name = x.get("name") if isinstance(x, dict) else None
            where = [name] if isinstance(name, str) and name else \
                fields[:-1] + ["%s[%d]" % (fields[-1] if fields else "", i)]
            out.append(_resolve(x, path, where, done))
    else:
        return v
    done[id(v)] = out
    return out


def _is_int(v):
    return isinstance(v, int) and not isinstance(v, bool)


def _to_array(m, path, field):
    if m.fields is None:
        raise ValueError("%s: %s: expected an opencv-matrix mapping of rows, cols, dt and data "
                         "(line %d)" % (path, field, m.line))
    f = m.fields
    for key in ("rows", "cols", "data"):
        if key not in f:
            raise ValueError("%s: %s: no '%s'" % (path, field, key))
    for key in ("rows", "cols"):
        if not (_is_int(f[key]) and f[key] >= 0):
            raise _bad(path, field + ": " + key, "a count >= 0", f[key])
    dt = f.get("dt", "d")
    kind = re.fullmatch(r"([1-9][0-9]?)?([ucwsifd])", dt) if isinstance(dt, str) else None
    if kind is None:
        raise _bad(path, field + ": dt", "one of u c w s i f d, after a channel count or not",
                   dt)
    channels, dtype = int(kind.group(1) or 1), np.dtype(OPENCV_DEPTHS[kind.group(2)])
    data = f["data"]
    if not isinstance(data, list):
        raise _bad(path, field + ": data", "a list of numbers", data)
    want = f["rows"] * f["cols"] * channels
    if len(data) != want:
        raise _bad(path, field + ": data", "%d numbers (rows %d x cols %d%s)" % (
            want, f["rows"], f["cols"], " x %d channels" % channels if channels > 1 else ""),
            "%d numbers" % len(data))
    integer = dtype.kind in "iu"
    lo, hi = (int(np.iinfo(dtype).min), int(np.iinfo(dtype).max)) if integer else (0, 0)
    values = []
    for i, x in enumerate(data):
        if not (_is_int(x) or isinstance(x, float)):
            raise _bad(path, "%s: data[%d]" % (field, i), "a number", x)
        if integer:
            if not ((_is_int(x) or x.is_integer()) and lo <= x <= hi):
                raise _bad(path, "%s: data[%d]" % (field, i), "an integer in %d..%d (dt %s)"
                           % (lo, hi, dt), x)
            values.append(int(x))
        else:
            try:
                values.append(float(x))
            except OverflowError:  # an integer past a double's range
                raise _bad(path, "%s: data[%d]" % (field, i), "a number a double can hold",
                           x) from None
    with np.errstate(over="ignore"):  # a double past float32's range becomes inf, as in cv
        a = np.array(values, dtype=np.int64 if integer else np.float64).astype(dtype)
    shape = (f["rows"], f["cols"]) + ((channels,) if channels > 1 else ())
    return a.reshape(shape)


def _check_pinhole(node, path, field):
    if not isinstance(node, dict):
        raise _bad(path, field, "a mapping of width, height, K, dist, R, t", node)
    for key in ("width", "height"):
        if key not in node:
            raise ValueError("%s: %s: %s: missing" % (path, field, key))
        if not (_is_int(node[key]) and node[key] > 0):
            raise _bad(path, "%s: %s" % (field, key), "a positive integer (pixels)", node[key])
    for key, shapes, what in (("K", ((3, 3),), "3x3"), ("dist", ((1, 5), (5, 1)), "1x5"),
                              ("R", ((3, 3),), "3x3"), ("t", ((3, 1), (1, 3)), "3x1")):
        if key not in node:
            raise ValueError("%s: %s: %s: missing" % (path, field, key))
        m = node[key]
        if not isinstance(m, np.ndarray):
            raise _bad(path, "%s: %s" % (field, key), "a %s !!opencv-matrix" % what, m)
        if m.shape not in shapes:
            raise _bad(path, "%s: %s" % (field, key), "a %s matrix" % what, m)
        if not np.all(np.isfinite(m)):
            raise _bad(path, "%s: %s" % (field, key), "finite numbers",
                       m.ravel()[~np.isfinite(m.ravel())][0])


def check_rig(doc, path):
    """doc (read_opencv_yaml of a rig.yaml) after the layout checks of loadRig; returns it."""
    cams = doc.get("cameras")
    if "cameras" not in doc:
        raise ValueError("%s: cameras: missing" % path)
    if not (isinstance(cams, list) and cams):
        raise _bad(path, "cameras", "a non-empty list of cameras", cams)
    seen = set()
    for i, cam in enumerate(cams):
        field = "cameras[%d]" % i
        if not isinstance(cam, dict):
            raise _bad(path, field, "a mapping of name, role, width, height, K, dist, R, t",
                       cam)
        name = cam.get("name")
        if not (isinstance(name, str) and name):
            raise _bad(path, field + ": name", "a camera name", name)
        if name in seen:
            raise _bad(path, field + ": name", "a name no camera before has", name)
        seen.add(name)
        if cam.get("role") not in ROLES:
            raise _bad(path, name + ": role", "scanner or marker", cam.get("role"))
        _check_pinhole(cam, path, name)
    if "projector" not in doc:
        raise ValueError("%s: projector: missing" % path)
    _check_pinhole(doc["projector"], path, "projector")
    return doc
