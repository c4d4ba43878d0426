"""Reading a recorded session's store from Python (docs/session-format.md, C++: store/reader.h).

    import handscan
    s = handscan.open_session("/var/lib/handscan/sessions/demo")
    s.cameras                     # ['cam_00', 'cam_01', ...], rig order
    s.sets                        # recorded sets, seq order: RecordedSet(seq, outcome, ...)
    s.dropped                     # {seq: cause} of the sets that were not recorded
    s.problems                    # what could not be read (a torn log tail, a bad manifest.json)
    img = s.frame(12, "cam_03")   # H x W uint8 (Mono8, BayerRG8) or H x W x 3 (RGB8)
    s.header(12, 3)               # the record header as a dict
    t = s.timestamps              # numpy arrays: seq, trigger_ns, host_ns, camera_ns, ...

Raw records come back as ``np.memmap`` views of the segment files (no copy, read-only); lz4
records are decoded (python3-lz4) into new arrays. Every record read is checked: magic, header
CRC32C, the header's fields, that it is the record the log says (seq, camera), and the payload
CRC32C (``verify=True``, the default; ``verify=False`` skips it for speed and may hand back
corrupt pixels). A bad record raises ValueError("FILE @ OFFSET: FIELD: ..."); a bad or
unreadable store.json or sets.jsonl raises ValueError("FILE: FIELD: expected X (got 'Y')").
Bad lines of sets.jsonl and an unreadable manifest.json do not stop the store from opening:
they are listed in ``problems`` (and ``manifest_problem``).

\\context A Session is not thread-safe (it caches the segment maps); open one per thread.

As a command: ``python3 -m handscan.session SESSION [--json] [--verify]`` prints a summary.
"""

import json
import os
import sys
from dataclasses import dataclass
from typing import NamedTuple, Optional, Tuple

import numpy as np

from . import record as rec

STORE_FORMAT = "handscan-store/1"
DROP_CAUSES = ("store_backlog", "storage_failed", "write_failed")
U64_END = 1 << 64        # seqs are u64 in the record header
SEGMENT_END = 1 << 32    # segment numbers are u32 (store::RecordRef)
OFFSET_END = 1 << 63     # a file offset (off_t)
I64_MIN, I64_END = -(1 << 63), 1 << 63


class RecordRef(NamedTuple):
    """Where one camera's record of a set is: segment seg_NNNNNN.hsr, byte offset in it."""
    camera: int
    segment: int
    offset: int


@dataclass(frozen=True)
class RecordedSet:
    """One recorded frame set (a line of sets.jsonl with records).

    records: one entry per camera of the rig (index = camera), None where the camera has no
    record (the set is `partial`).
    """
    seq: int
    outcome: str  # complete | partial
    trigger_ns: int
    records: Tuple[Optional[RecordRef], ...]
    recovered: bool = False  # rebuilt by `handscan session repair` from the segment headers

    @property
    def present(self):
        """Indices of the cameras with a record in this set."""
        return [c for c, r in enumerate(self.records) if r is not None]


class Timestamps(NamedTuple):
    """Per-set, per-camera figures of the recorded sets (rows: sets in seq order, columns:
    cameras in rig order). Where a camera has no record `present` is False and the other
    columns hold 0 (status: -1)."""
    seq: np.ndarray          # (N,) uint64
    trigger_ns: np.ndarray   # (N,) int64, CLOCK_MONOTONIC of the trigger pulse (from the log)
    host_ns: np.ndarray      # (N, C) int64, CLOCK_MONOTONIC when the frame was complete
    camera_ns: np.ndarray    # (N, C) int64, the camera's own clock
    frame_id: np.ndarray     # (N, C) int64, the camera's frame (block) id
    status: np.ndarray       # (N, C) int8, index into handscan.record.STATUSES, -1 absent
    present: np.ndarray      # (N, C) bool


def _bad(path, field, expected, got):
    got = json.dumps(got)
    if len(got) > 200:
        got = got[:200] + "..."
    return ValueError("%s: %s: expected %s (got '%s')" % (path, field, expected, got))


def _parse_json(text):
    """json.loads that raises ValueError (not RecursionError) on absurdly nested input."""
    try:
        return json.loads(text)
    except RecursionError:
        raise ValueError("nested too deeply") from None


def _folder_name(v):
    """A string usable as one folder name (a camera's frames/<name>/)."""
    return isinstance(v, str) and v not in ("", ".", "..") and "/" not in v and "\0" not in v


def _load_layout(session):
    path = os.path.join(session, "store.json")
    try:
        with open(path, "rb") as f:
            text = f.read()
    except OSError as e:
        raise ValueError("%s: cannot read (is this a session recorded with frames?): %s"
                         % (path, e.strerror or e)) from None
    try:
        j = _parse_json(text)
    except ValueError as e:
        raise ValueError("%s: not JSON: %s" % (path, e)) from None
    if not isinstance(j, dict):
        raise ValueError("%s: expected a JSON object" % path)
    for key in ("format", "codec", "segment_bytes", "header_bytes", "cameras", "roots"):
        if key not in j:
            raise ValueError("%s: %s: missing" % (path, key))
    if j["format"] != STORE_FORMAT:
        raise _bad(path, "format", STORE_FORMAT, j["format"])
    if j["codec"] not in rec.CODECS:
        raise _bad(path, "codec", "raw or lz4", j["codec"])
    if not isinstance(j["segment_bytes"], int) or isinstance(j["segment_bytes"], bool) or \
            j["segment_bytes"] <= 0:
        raise _bad(path, "segment_bytes", "a positive integer", j["segment_bytes"])
    if j["header_bytes"] != rec.HEADER_BYTES:
        raise _bad(path, "header_bytes", rec.HEADER_BYTES, j["header_bytes"])
    if j.get("record_align", rec.RECORD_ALIGN) != rec.RECORD_ALIGN:
        raise _bad(path, "record_align", rec.RECORD_ALIGN, j["record_align"])
    cams = j["cameras"]
    if not isinstance(cams, list) or not cams or not all(_folder_name(c) for c in cams):
        raise _bad(path, "cameras", "a list of camera names", cams)
    twice = next((c for i, c in enumerate(cams) if c in cams[:i]), None)
    if twice is not None:
        raise _bad(path, "cameras", "distinct camera names", twice)
    roots = j["roots"]
    if not isinstance(roots, list) or not roots or \
            not all(isinstance(r, str) and "\0" not in r for r in roots):
        raise _bad(path, "roots", "a list of folders", roots)
    return j


def _decode_line(j, cameras):
    """A parsed log line as ("dropped", seq, cause) or ("set", RecordedSet); raises ValueError
    with why for a line that is not a valid set line."""
    def uint(v, end=U64_END):
        return isinstance(v, int) and not isinstance(v, bool) and 0 <= v < end

    if not isinstance(j, dict) or not uint(j.get("seq")):
        raise ValueError("seq: missing or not a non-negative integer")
    seq = j["seq"]
    if "dropped" in j:
        if not isinstance(j["dropped"], str):
            raise ValueError("dropped: expected a cause")
        return ("dropped", seq, j["dropped"])
    if not isinstance(j.get("outcome"), str):
        raise ValueError("outcome: missing")
    trigger_ns = j.get("trigger_ns", 0)
    if not isinstance(trigger_ns, int) or isinstance(trigger_ns, bool) or \
            not I64_MIN <= trigger_ns < I64_END:
        trigger_ns = 0  # as store::decodeSetLine: not a 64-bit integer, no trigger time
    if not isinstance(j.get("records"), list):
        raise ValueError("records: missing")
    records = [None] * cameras
    for r in j["records"]:
        if not (isinstance(r, list) and len(r) == 3 and uint(r[0]) and
                uint(r[1], SEGMENT_END) and uint(r[2], OFFSET_END)):
            raise ValueError("records: expected [camera, segment, offset] (got %s)"
                             % json.dumps(r)[:200])
        if r[0] >= cameras:
            raise ValueError("records: camera %d: expected 0..%d" % (r[0], cameras - 1))
        if records[r[0]] is not None:
            raise ValueError("records: camera %d: listed twice" % r[0])
        records[r[0]] = RecordRef(*r)
    return ("set", RecordedSet(seq, j["outcome"], trigger_ns, tuple(records),
                               bool(j.get("recovered", False))))


class Session:
    """A recorded session's store, opened for reading. See the module's documentation."""

    def __init__(self, path, verify=True):
        self.path = os.path.abspath(os.fspath(path))
        self.name = os.path.basename(self.path.rstrip(os.sep))
        self.verify = verify
        self.layout = _load_layout(self.path)
        self.cameras = list(self.layout["cameras"])
        self.codec = self.layout["codec"]
        self.segment_bytes = self.layout["segment_bytes"]
        self.roots = [r if os.path.isabs(r) else os.path.normpath(os.path.join(self.path, r))
                      for r in self.layout["roots"]]
        self.problems = []
        self.manifest_problem = None  # why manifest.json could not be read, or None
        self.manifest = self._load_manifest()
        self.sets, self.dropped = self._load_log()
        self._by_seq = {s.seq: s for s in self.sets}
        self._maps = {}
        self._timestamps = None

    # -- files -----------------------------------------------------------------------------

    def _load_manifest(self):
        """manifest.json as a dict; {} when absent or unreadable. The store does not need it
        (store.json and sets.jsonl are the store), so a bad one is a problem, not an error."""
        path = os.path.join(self.path, "manifest.json")
        if not os.path.lexists(path):
            return {}
        why = None
        try:
            with open(path, "rb") as f:
                j = _parse_json(f.read())
        except OSError as e:
            why = "cannot read: %s" % (e.strerror or e)
        except ValueError as e:
            why = "not JSON: %s" % e
        else:
            if isinstance(j, dict):
                return j
            why = "expected a JSON object (got %s)" % type(j).__name__
        self.manifest_problem = "%s: %s (ignored: the store reads without it)" % (path, why)
        self.problems.append(self.manifest_problem)
        return {}

    def _load_log(self):
        path = os.path.join(self.path, "sets.jsonl")
        try:
            with open(path, "rb") as f:
                data = f.read()
        except FileNotFoundError:
            self.problems.append("%s: missing (no set was committed)" % path)
            return [], {}
        except OSError as e:
            raise ValueError("%s: cannot read: %s" % (path, e.strerror or e)) from None
        lines = data.split(b"\n")
        clean_end = lines[-1] == b""  # the file ends with a newline (or is empty)
        if clean_end:
            lines.pop()
        sets, dropped = {}, {}
        for n, line in enumerate(lines, 1):
            if not line.strip():
                continue
            torn = n == len(lines) and not clean_end  # no newline after it: maybe cut
            try:
                try:
                    j = json.loads(line)
                except RecursionError:
                    raise ValueError("not a set line (JSON nested too deeply)") from None
                except ValueError:
                    raise ValueError("not a whole JSON line") from None
                kind, *rest = _decode_line(j, len(self.cameras))
            except ValueError as e:
                self.problems.append("%s line %d: %s (%s)" % (
                    path, n, e, "a torn tail: skipped" if torn else "skipped"))
                continue
            if torn:
                self.problems.append("%s line %d: no newline at the end (kept: it is a whole "
                                     "line)" % (path, n))
            seq = rest[0].seq if kind == "set" else rest[0]
            if seq in sets or seq in dropped:
                self.problems.append("%s line %d: set %d: listed before (skipped)"
                                     % (path, n, seq))
                continue
            if kind == "set":
                sets[seq] = rest[0]
            else:
                dropped[seq] = rest[1]
        return [sets[k] for k in sorted(sets)], {k: dropped[k] for k in sorted(dropped)}

    def segment_path(self, camera, segment):
        """The path of camera `camera`'s (index or name) segment file number `segment`."""
        c = self.camera_index(camera)
        return os.path.join(self.roots[c % len(self.roots)], "frames", self.cameras[c],
                            "seg_%06d.hsr" % segment)

    def _map(self, path, need):
        """The segment file mapped read-only, holding at least `need` bytes if it can."""
        mm = self._maps.get(path)
        if mm is None or len(mm) < need:
            try:
                size = os.path.getsize(path)
                mm = np.memmap(path, dtype=np.uint8, mode="r") if size else \
                    np.zeros(0, dtype=np.uint8)
            except OSError as e:
                raise ValueError("%s: segment file: cannot open: %s"
                                 % (path, e.strerror or e)) from None
            except ValueError as e:  # emptied between the stat and the map
                raise ValueError("%s: segment file: cannot open: %s" % (path, e)) from None
            self._maps[path] = mm
        return mm

    def close(self):
        """Lets go of the segment maps (arrays already handed out keep theirs alive)."""
        self._maps.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- lookup ----------------------------------------------------------------------------

    def camera_index(self, camera):
        """A camera's rig index from its index or its name."""
        if isinstance(camera, (int, np.integer)):
            if not 0 <= camera < len(self.cameras):
                raise KeyError("camera %d: expected 0..%d" % (camera, len(self.cameras) - 1))
            return int(camera)
        try:
            return self.cameras.index(camera)
        except ValueError:
            raise KeyError("camera '%s': not a camera of this session (%s ...)"
                           % (camera, ", ".join(self.cameras[:3]))) from None

    def set(self, seq):
        """The recorded set `seq`; KeyError when it was dropped or is not in the log."""
        s = self._by_seq.get(int(seq))
        if s is None:
            if int(seq) in self.dropped:
                raise KeyError("set %d: dropped (%s)" % (seq, self.dropped[int(seq)]))
            raise KeyError("set %d: not in %s" % (seq, os.path.join(self.path, "sets.jsonl")))
        return s

    @property
    def seqs(self):
        """The recorded sets' seqs, ascending, as a uint64 array."""
        return np.array([s.seq for s in self.sets], dtype=np.uint64)

    def record_location(self, seq, camera):
        """(segment path, offset) of a record; KeyError when the set has no record of it."""
        s, c = self.set(seq), self.camera_index(camera)
        r = s.records[c]
        if r is None:
            raise KeyError("set %d: no record of camera %s (the set is %s)"
                           % (s.seq, self.cameras[c], s.outcome))
        return self.segment_path(c, r.segment), r.offset

    # -- records ---------------------------------------------------------------------------

    def _read(self, seq, camera):
        """(header dict, payload view, path, offset) of a record, checked against the log."""
        c = self.camera_index(camera)
        path, offset = self.record_location(seq, c)
        mm = self._map(path, offset + rec.HEADER_BYTES)
        if offset % rec.RECORD_ALIGN:
            raise ValueError("%s @ %d: offset: expected a multiple of %d (from sets.jsonl)"
                             % (path, offset, rec.RECORD_ALIGN))
        h = rec.check_header(mm[offset:offset + rec.HEADER_BYTES], path, offset)
        where = "%s @ %d" % (path, offset)
        if h["seq"] != int(seq):
            raise ValueError("%s: set seq: expected %d (from sets.jsonl) (got %d)"
                             % (where, seq, h["seq"]))
        if h["camera"] != c:
            raise ValueError("%s: camera: expected %d (got %d)" % (where, c, h["camera"]))
        if h["camera_name"] != self.cameras[c].encode()[:31].decode("utf-8", "replace"):
            raise ValueError("%s: camera name: expected '%s' (got '%s')"
                             % (where, self.cameras[c], h["camera_name"]))
        start = offset + rec.HEADER_BYTES
        end = start + h["payload_bytes"]
        mm = self._map(path, end)
        if end > len(mm):
            raise ValueError("%s: torn record: payload: expected %d bytes (the file ends %d "
                             "bytes after the header)" % (where, h["payload_bytes"],
                                                         max(0, len(mm) - start)))
        return h, mm[start:end], path, offset

    def header(self, seq, camera):
        """The header of camera `camera`'s (index or name) record of set `seq`, as a dict:
        seq, camera, camera_name, status (name), frame_id, camera_timestamp_ns,
        host_timestamp_ns, trigger_ns, format (name), width, height, codec, payload_bytes,
        raw_bytes, record_bytes, payload_crc."""
        return self._read(seq, camera)[0]

    def frame(self, seq, camera, verify=None):
        """The frame camera `camera` (index or name) recorded for set `seq`.

        H x W uint8 for Mono8 and BayerRG8 (the mosaic, R at (0, 0)), H x W x 3 for RGB8.
        Raw records: a read-only np.memmap view of the segment (no copy). lz4: a new array.
        `verify` (default: the session's, True unless opened with verify=False) checks the
        payload CRC32C: a mismatch raises ValueError("SEGMENT @ OFFSET: payload_crc: ...").
        verify=False skips it (faster, but a corrupt payload comes back as wrong pixels).
        """
        h, payload, path, offset = self._read(seq, camera)
        if self.verify if verify is None else verify:
            rec.check_payload(h, payload, path, offset)
        return rec.decode_payload(h, payload, path, offset)

    def frames(self, seq, verify=None):
        """{camera name: frame} of every camera with a record in set `seq`."""
        return {self.cameras[c]: self.frame(seq, c, verify) for c in self.set(seq).present}

    @property
    def timestamps(self):
        """Timestamps (and frame ids, statuses) of every record, read from their headers."""
        if self._timestamps is None:
            self._timestamps = self._read_timestamps()
        return self._timestamps

    def _read_timestamps(self):
        n, cams = len(self.sets), len(self.cameras)
        t = Timestamps(self.seqs, np.array([s.trigger_ns for s in self.sets], dtype=np.int64),
                       np.zeros((n, cams), np.int64), np.zeros((n, cams), np.int64),
                       np.zeros((n, cams), np.int64), np.full((n, cams), -1, np.int8),
                       np.zeros((n, cams), bool))
        span = np.arange(rec.HEADER_BYTES)
        for c in range(cams):
            by_segment = {}
            for i, s in enumerate(self.sets):
                r = s.records[c]
                if r is not None:
                    by_segment.setdefault(r.segment, []).append((i, r.offset))
            for segment, rows in by_segment.items():
                path = self.segment_path(c, segment)
                idx = np.array([i for i, _ in rows])
                offs = np.array([o for _, o in rows], dtype=np.int64)
                mm = self._map(path, int(offs.max()) + rec.HEADER_BYTES)
                for i, o in rows:
                    if o + rec.HEADER_BYTES > len(mm) or o % rec.RECORD_ALIGN:
                        self._read(self.sets[i].seq, c)  # raises, naming the record
                heads = rec.check_headers(mm[offs[:, None] + span], [path] * len(rows),
                                          offs.tolist())
                want = t.seq[idx]
                for k in np.flatnonzero((heads["seq"] != want) | (heads["camera"] != c)):
                    self._read(self.sets[idx[k]].seq, c)  # raises, naming the field
                t.host_ns[idx, c] = heads["host_timestamp_ns"]
                t.camera_ns[idx, c] = heads["camera_timestamp_ns"]
                t.frame_id[idx, c] = heads["frame_id"]
                t.status[idx, c] = heads["status"]
                t.present[idx, c] = True
        for a in t:
            a.setflags(write=False)
        return t

    def check(self, verify_payload=True):
        """Reads every record of every recorded set; returns the problems found (strings,
        empty when all is well) instead of raising."""
        found = []
        for s in self.sets:
            for c in s.present:
                try:
                    if verify_payload:
                        self.frame(s.seq, c, verify=True)
                    else:
                        self._read(s.seq, c)
                except ValueError as e:
                    found.append("set %d, %s: %s" % (s.seq, self.cameras[c], e))
        return found

    def __repr__(self):
        return "<handscan.Session %s: %d cameras, %d sets recorded, %d dropped, codec %s>" % (
            self.path, len(self.cameras), len(self.sets), len(self.dropped), self.codec)


def open_session(path, verify=True):
    """Opens a recorded session's store (the folder holding store.json and sets.jsonl).

    verify=True (the default): every frame() also checks its payload CRC32C, so that a
    corrupt record raises instead of handing back wrong pixels (~15 ms per 1600x1200 frame);
    verify=False skips that check for speed. Raises ValueError naming the file when the
    folder has no valid store (store.json missing or bad, sets.jsonl unreadable).
    """
    return Session(path, verify=verify)


# -- command -----------------------------------------------------------------------------

def summary(session, headers=False):
    """The session's contents as plain JSON-ready data (the --json output)."""
    out = {
        "session": session.path,
        "format": session.layout["format"],
        "codec": session.codec,
        "cameras": session.cameras,
        "roots": session.roots,
        "state": session.manifest.get("state"),
        "sets_recorded": len(session.sets),
        "sets_dropped": len(session.dropped),
        "dropped_by_cause": {cause: sum(1 for v in session.dropped.values() if v == cause)
                             for cause in sorted(set(DROP_CAUSES) |
                                                 set(session.dropped.values()))},
        "sets": [],
        "dropped": [{"seq": k, "cause": v} for k, v in session.dropped.items()],
        "problems": list(session.problems),
    }
    for s in session.sets:
        j = {"seq": s.seq, "outcome": s.outcome, "trigger_ns": s.trigger_ns,
             "records": [list(r) for r in s.records if r is not None]}
        if s.recovered:
            j["recovered"] = True
        if headers:
            j["headers"] = [session.header(s.seq, c) for c in s.present]
        out["sets"].append(j)
    return out


def main(argv=None):
    import argparse
    p = argparse.ArgumentParser(prog="python3 -m handscan.session",
                                description="Summary of a recorded session's store")
    p.add_argument("session", help="the session folder (holding store.json)")
    p.add_argument("--json", action="store_true", help="print the sets, drops and problems "
                   "as JSON")
    p.add_argument("--headers", action="store_true", help="with --json: every record's header")
    p.add_argument("--verify", action="store_true", help="read every record and check its "
                   "payload CRC (slow)")
    a = p.parse_args(argv)
    try:
        s = open_session(a.session)
    except ValueError as e:
        print("handscan.session: %s" % e, file=sys.stderr)
        return 2
    bad = s.check(verify_payload=True) if a.verify else []
    if a.json:
        out = summary(s, headers=a.headers)
        if a.verify:
            out["bad_records"] = bad
        json.dump(out, sys.stdout, indent=1)
        print()
    else:
        seqs = s.seqs
        print("%s: %s, codec %s, %d cameras, %d root(s)" % (
            s.path, s.manifest.get("state", "no manifest"), s.codec, len(s.cameras),
            len(s.roots)))
        frames = sum(len(x.present) for x in s.sets)
        partial = sum(1 for x in s.sets if x.outcome != "complete")
        print("  sets: %d recorded%s (%d partial), %d frames" % (
            len(s.sets), " (seq %d..%d)" % (seqs[0], seqs[-1]) if len(seqs) else "", partial,
            frames))
        causes = {}
        for v in s.dropped.values():
            causes[v] = causes.get(v, 0) + 1
        print("  dropped: %d%s" % (len(s.dropped), "".join(
            ", %s %d" % kv for kv in sorted(causes.items()))))
        if len(s.sets) > 1:
            span = (s.sets[-1].trigger_ns - s.sets[0].trigger_ns) / 1e9
            print("  triggers: %.3f s from first to last" % span)
        for line in s.problems:
            print("  problem: %s" % line)
        if a.verify:
            print("  verify: %d records checked, %d bad" % (frames, len(bad)))
            for line in bad:
                print("  bad record: %s" % line)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
