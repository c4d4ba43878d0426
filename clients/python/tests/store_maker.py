"""Writes small session stores by hand, straight from docs/session-format.md, for the reader's
tests. Deliberately independent of handscan.record: headers are packed with struct, CRCs come
from a bitwise CRC32C written out here."""

import json
import os
import struct

import numpy as np

FORMATS = {"Mono8": 0, "BayerRG8": 1, "RGB8": 2}
CODECS = {"raw": 0, "lz4": 1}


def crc32c_bitwise(data, crc=0):
    crc ^= 0xFFFFFFFF
    for b in bytes(data):
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


def record_bytes(payload):
    return (512 + payload + 4095) // 4096 * 4096


def payload_of(image, fmt, codec):
    raw = np.ascontiguousarray(image, dtype=np.uint8)
    if codec == "raw":
        return raw.tobytes()
    import lz4.block
    h, w = raw.shape[:2]
    if fmt == "BayerRG8" and w % 2 == 0 and h % 2 == 0:
        raw = np.concatenate([raw[0::2, 0::2].ravel(), raw[0::2, 1::2].ravel(),
                              raw[1::2, 0::2].ravel(), raw[1::2, 1::2].ravel()])
    return lz4.block.compress(raw.tobytes(), mode="default", store_size=False)


def pack_header(seq, camera, name, fmt, width, height, codec, payload, raw_bytes, status=0,
                frame_id=0, camera_ns=0, host_ns=0, trigger_ns=0):
    head = bytearray(512)
    head[0:8] = b"HSCANREC"
    struct.pack_into("<IIQIIQqqqIIIIQQQ", head, 8, 1, 512, seq, camera, status, frame_id,
                     camera_ns, host_ns, trigger_ns, FORMATS[fmt], width, height, CODECS[codec],
                     len(payload), raw_bytes, record_bytes(len(payload)))
    head[104:104 + min(31, len(name))] = name.encode()[:31]
    struct.pack_into("<I", head, 136, crc32c_bitwise(payload))
    struct.pack_into("<I", head, 140, crc32c_bitwise(head[:140]))
    return head


class StoreMaker:
    """A session folder written record by record.

    sets: add_set(seq, {camera: image}, outcome) writes each camera's record at the end of its
    segment and appends the log line; add_dropped(seq, cause) appends a drop.
    """

    def __init__(self, session, cameras, codec="raw", roots=(".",), segment_bytes=1 << 30,
                 formats=None):
        self.session = session
        self.cameras = list(cameras)
        self.codec = codec
        self.roots = list(roots)
        self.segment_bytes = segment_bytes
        self.formats = formats or {}
        self.lines = []
        self.segments = [0] * len(self.cameras)
        self.ends = [0] * len(self.cameras)
        os.makedirs(session, exist_ok=True)
        with open(os.path.join(session, "store.json"), "w") as f:
            json.dump({"format": "handscan-store/1", "codec": codec,
                       "segment_bytes": segment_bytes, "header_bytes": 512,
                       "record_align": 4096, "cameras": self.cameras, "roots": self.roots}, f,
                      indent=2)
        with open(os.path.join(session, "manifest.json"), "w") as f:
            json.dump({"state": "finished", "store": {"codec": codec}}, f)

    def root(self, c):
        r = self.roots[c % len(self.roots)]
        return r if os.path.isabs(r) else os.path.join(self.session, r)

    def path(self, c, segment):
        return os.path.join(self.root(c), "frames", self.cameras[c], "seg_%06d.hsr" % segment)

    def write_record(self, seq, c, image, status=0, trigger_ns=0):
        fmt = self.formats.get(c, "BayerRG8")
        h, w = image.shape[:2]
        payload = payload_of(image, fmt, self.codec)
        head = pack_header(seq, c, self.cameras[c], fmt, w, h, self.codec, payload,
                           image.size, status=status, frame_id=65400 + seq,
                           camera_ns=1000 * seq + c, host_ns=trigger_ns + 5000 + c,
                           trigger_ns=trigger_ns)
        block = bytes(head) + payload
        block += bytes(record_bytes(len(payload)) - len(block))
        if self.ends[c] >= self.segment_bytes:
            self.segments[c] += 1
            self.ends[c] = 0
        path = self.path(c, self.segments[c])
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "r+b" if os.path.exists(path) else "wb") as f:
            f.seek(self.ends[c])
            f.write(block)
        ref = [c, self.segments[c], self.ends[c]]
        self.ends[c] += len(block)
        return ref

    def add_set(self, seq, images, outcome=None, trigger_ns=None, status=None):
        trigger_ns = 1_000_000_000 + 100_000_000 * seq if trigger_ns is None else trigger_ns
        refs = [self.write_record(seq, c, images[c], (status or {}).get(c, 0), trigger_ns)
                for c in sorted(images)]
        outcome = outcome or ("complete" if len(images) == len(self.cameras) else "partial")
        self.append({"seq": seq, "outcome": outcome, "trigger_ns": trigger_ns,
                     "records": refs})
        return refs

    def add_dropped(self, seq, cause="store_backlog"):
        self.append({"seq": seq, "dropped": cause})

    def append(self, obj):
        self.append_text(json.dumps(obj, separators=(",", ":")) + "\n")

    def append_text(self, text):
        with open(os.path.join(self.session, "sets.jsonl"), "a") as f:
            f.write(text)

    def patch(self, c, segment, offset, data):
        """Overwrites bytes of a segment file (to corrupt a record)."""
        with open(self.path(c, segment), "r+b") as f:
            f.seek(offset)
            f.write(data)
