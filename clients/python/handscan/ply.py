"""Binary little-endian PLY, read and written with numpy (the shapes of ``handscan analyze``).

    ply = handscan.ply.read_ply("segments/T1.ply")
    ply.vertex["x"], ply.vertex.dtype.names   # a structured array, one field per property
    ply.xyz                                   # (V, 3) float64 view of x y z
    ply.faces                                 # (F, 3) int64 triangles, a list of arrays for
                                              #   mixed polygons, None without a face element
    write_ply("out.ply", {"x": x, "y": y, "z": z, "red": r}, faces=tri)

Scalar properties of any PLY type (char uchar short ushort int uint float double and their
int8 ... float64 spellings); list properties (e.g. ``property list uchar int
vertex_indices``) in any element. Other elements are read into ``ply.elements``. ASCII and
big-endian files are refused with a message naming the file.
"""

import os
from typing import NamedTuple, Optional

import numpy as np

TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "<i2", "int16": "<i2", "ushort": "<u2", "uint16": "<u2",
    "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4",
    "float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8",
}
# numpy kind+size -> the PLY name the writer uses
NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint",
         "f4": "float", "f8": "double"}


class Ply(NamedTuple):
    vertex: np.ndarray           # structured, one field per vertex property
    faces: Optional[object]      # (F, 3) int64, a list of index arrays, or None
    elements: dict               # every element by name: structured array (lists: object)
    comments: list               # the header's comment lines

    @property
    def xyz(self):
        return np.stack([self.vertex["x"], self.vertex["y"], self.vertex["z"]], axis=1) \
            .astype(np.float64)


class PlyError(ValueError):
    pass


def _header(path, f):
    if f.readline().rstrip(b"\r\n") != b"ply":
        raise PlyError("%s: not a PLY file (no 'ply' magic)" % path)
    elements, comments, fmt = [], [], None
    while True:
        raw = f.readline()
        if not raw:
            raise PlyError("%s: header ends before end_header" % path)
        words = raw.decode("ascii", "replace").split()
        if not words:
            continue
        key = words[0]
        if key == "end_header":
            break
        if key == "format":
            fmt = words[1:]
            if len(fmt) < 1 or fmt[0] != "binary_little_endian":
                raise PlyError("%s: format: expected binary_little_endian (got '%s')"
                               % (path, " ".join(fmt)))
        elif key in ("comment", "obj_info"):
            comments.append(raw.decode("utf-8", "replace").rstrip("\r\n")[len(key) + 1:])
        elif key == "element":
            if len(words) != 3 or not (words[2].isascii() and words[2].isdigit()):
                raise PlyError("%s: element: expected 'element NAME COUNT' (got '%s')"
                               % (path, " ".join(words)[:80]))
            if any(e[0] == words[1] for e in elements):
                raise PlyError("%s: element %s: listed twice" % (path, words[1]))
            elements.append((words[1], int(words[2]), []))
        elif key == "property":
            if not elements:
                raise PlyError("%s: property before any element" % path)
            if len(words) == 5 and words[1] == "list":
                if words[2] not in TYPES or words[3] not in TYPES:
                    raise PlyError("%s: element %s: unknown list type in '%s'"
                                   % (path, elements[-1][0], " ".join(words)[:80]))
                if np.dtype(TYPES[words[2]]).kind not in "iu":
                    raise PlyError("%s: element %s: property %s: count type: expected an "
                                   "integer type (got '%s')"
                                   % (path, elements[-1][0], words[4], words[2]))
                prop = (words[4], TYPES[words[2]], TYPES[words[3]])
            elif len(words) == 3 and words[1] in TYPES:
                prop = (words[2], TYPES[words[1]], None)
            else:
                raise PlyError("%s: element %s: unknown property '%s'"
                               % (path, elements[-1][0], " ".join(words)[:80]))
            if any(q[0] == prop[0] or "_n_" + q[0] == prop[0] or q[0] == "_n_" + prop[0]
                   for q in elements[-1][2]):
                raise PlyError("%s: element %s: property %s: listed twice"
                               % (path, elements[-1][0], prop[0]))
            elements[-1][2].append(prop)
        else:
            raise PlyError("%s: unknown header line '%s'" % (path, " ".join(words)[:80]))
    if fmt is None:
        raise PlyError("%s: no format line in the header" % path)
    return elements, comments


def _read_element(path, name, count, props, buf, pos):
    """Returns (array, new position). Fixed-size rows are one frombuffer; an element with
    list properties is read as fixed-size when every row has the first row's list lengths."""
    if count and not props:
        raise PlyError("%s: element %s: %d rows but no property" % (path, name, count))
    # The fewest bytes a row can take (lists empty): a count the file cannot hold fails here,
    # before anything is allocated for it.
    least = sum(np.dtype(p[1]).itemsize for p in props)
    if pos + least * count > len(buf):
        if all(p[2] is None for p in props):
            raise PlyError("%s: element %s: file ends after %d of %d rows"
                           % (path, name, (len(buf) - pos) // max(least, 1), count))
        raise PlyError("%s: element %s: file ends before row %d of %d (a row takes at least "
                       "%d bytes, %d are left)" % (path, name, (len(buf) - pos) // least,
                                                   count, least, len(buf) - pos))
    if all(p[2] is None for p in props):
        dt = np.dtype([(p[0], p[1]) for p in props])
        end = pos + dt.itemsize * count
        if end > len(buf):
            raise PlyError("%s: element %s: file ends after %d of %d rows"
                           % (path, name, (len(buf) - pos) // max(dt.itemsize, 1), count))
        return np.frombuffer(buf, dt, count, pos), end
    if count == 0:
        return np.zeros(0, [(p[0], object) for p in props]), pos
    # Guess the layout from the first row, then check every row's counts.
    fields, p = [], pos
    for pname, t, item in props:
        if item is None:
            fields.append((pname, t))
            p += np.dtype(t).itemsize
        else:
            if p + np.dtype(t).itemsize > len(buf):
                raise PlyError("%s: element %s: file ends in its first row" % (path, name))
            n = int(np.frombuffer(buf, t, 1, p)[0])
            if n < 0:
                raise PlyError("%s: element %s: row 0: %s: expected a list length >= 0 "
                               "(got %d)" % (path, name, pname, n))
            if p + np.dtype(t).itemsize + n * np.dtype(item).itemsize > len(buf):
                raise PlyError("%s: element %s: file ends in its first row" % (path, name))
            fields.append(("_n_" + pname, t))
            fields.append((pname, item, (n,)))
            p += np.dtype(t).itemsize + n * np.dtype(item).itemsize
    dt = np.dtype(fields)
    if pos + dt.itemsize * count <= len(buf):
        rows = np.frombuffer(buf, dt, count, pos)
        ok = all(np.all(rows["_n_" + q[0]] == dt[q[0]].shape[0]) for q in props if q[2])
        if ok:
            return rows, pos + dt.itemsize * count
    # Mixed lengths: one row at a time.
    out = np.empty(count, [(q[0], object) for q in props])
    for r in range(count):
        for pname, t, item in props:
            size = np.dtype(t).itemsize
            if pos + size > len(buf):
                raise PlyError("%s: element %s: file ends in row %d of %d"
                               % (path, name, r, count))
            v = np.frombuffer(buf, t, 1, pos)[0]
            pos += size
            if item is not None:
                n, isize = int(v), np.dtype(item).itemsize
                if n < 0:
                    raise PlyError("%s: element %s: row %d: %s: expected a list length >= 0 "
                                   "(got %d)" % (path, name, r, pname, n))
                if pos + n * isize > len(buf):
                    raise PlyError("%s: element %s: file ends in row %d of %d"
                                   % (path, name, r, count))
                v = np.frombuffer(buf, item, n, pos)
                pos += n * isize
            out[pname][r] = v
    return out, pos


def read_ply(path):
    """Reads a binary little-endian PLY file; raises PlyError (a ValueError) naming the file."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            elements, comments = _header(path, f)
            buf = f.read()
    except OSError as e:
        raise PlyError("%s: cannot read (%s)" % (path, e.strerror or e)) from None
    pos, out = 0, {}
    for name, count, props in elements:
        out[name], pos = _read_element(path, name, count, props, buf, pos)
    if "vertex" not in out:
        raise PlyError("%s: no vertex element" % path)
    vertex = out["vertex"]
    if any(p[2] is not None for e in elements if e[0] == "vertex" for p in e[2]):
        raise PlyError("%s: vertex element has list properties" % path)
    faces = None
    if "face" in out:
        face = out["face"]
        face_props = {p[0]: p for e in elements if e[0] == "face" for p in e[2]}
        key = next((n for n in ("vertex_indices", "vertex_index") if n in face_props), None)
        if key is None or face_props[key][2] is None:
            raise PlyError("%s: face element has no vertex_indices list" % path)
        if np.dtype(face_props[key][2]).kind not in "iu":
            raise PlyError("%s: element face: property %s: expected integer indices (got %s)"
                           % (path, key, np.dtype(face_props[key][2]).name))
        col = face[key]
        if col.dtype == object:
            faces = [np.asarray(v, np.int64) for v in col]
        else:
            faces = np.asarray(col, np.int64).reshape(len(face), -1)
        parts = [v for v in (faces if isinstance(faces, list) else [faces]) if np.size(v)]
        top = max((int(np.max(v)) for v in parts), default=-1)
        low = min((int(np.min(v)) for v in parts), default=0)
        if top >= len(vertex) or low < 0:
            raise PlyError("%s: face refers to vertex %d of %d" % (
                path, top if top >= len(vertex) else low, len(vertex)))
    return Ply(vertex, faces, out, comments)


def write_ply(path, vertex, faces=None, comments=()):
    """Writes binary little-endian PLY. vertex: a structured array or {name: 1-D array} (in
    order; dtypes kept, float64 kept as double); faces: (F, k) integer array, written as
    ``list uchar int vertex_indices``."""
    if isinstance(vertex, np.ndarray) and vertex.dtype.names:
        cols = [(n, vertex[n]) for n in vertex.dtype.names]
    else:
        cols = [(n, np.asarray(v)) for n, v in vertex.items()]
    count = len(cols[0][1]) if cols else 0
    fields = []
    for n, v in cols:
        if v.shape != (count,):
            raise ValueError("write_ply: property %s: expected shape (%d,) (got %s)"
                             % (n, count, v.shape))
        key = v.dtype.kind + str(v.dtype.itemsize)
        if key not in NAMES:
            raise ValueError("write_ply: property %s: no PLY type for %s" % (n, v.dtype))
        fields.append((n, "<" + key))
    rows = np.empty(count, fields)
    for n, v in cols:
        rows[n] = v
    head = ["ply", "format binary_little_endian 1.0"]
    head += ["comment " + c for c in comments]
    head.append("element vertex %d" % count)
    head += ["property %s %s" % (NAMES[t[1:]], n) for n, t in fields]
    tri = None
    if faces is not None:
        f = np.asarray(faces, np.int64)
        if f.ndim != 2 or f.shape[1] > 255:
            raise ValueError("write_ply: faces: expected (F, k) indices (got %s)" % (f.shape,))
        tri = np.empty(len(f), [("n", "u1"), ("i", "<i4", (f.shape[1],))])
        tri["n"], tri["i"] = f.shape[1], f
        head += ["element face %d" % len(f), "property list uchar int vertex_indices"]
    head.append("end_header")
    with open(path, "wb") as out:
        out.write(("\n".join(head) + "\n").encode("ascii"))
        out.write(rows.tobytes())
        if tri is not None:
            out.write(tri.tobytes())
