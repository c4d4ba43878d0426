"""One record of the session store: a 512-byte header, the payload, zero padding to 4 KiB.

The layout is docs/session-format.md (C++: store/record.h). All little-endian:

     0 char[8] magic "HSCANREC"     8 u32 version (1)           12 u32 header bytes (512)
    16 u64 set seq (trigger)       24 u32 camera (rig index)    28 u32 frame status
    32 u64 camera frame id         40 i64 camera timestamp, ns  48 i64 host timestamp, ns
    56 i64 trigger time, ns        64 u32 pixel format          68 u32 width
    72 u32 height                  76 u32 codec (0 raw, 1 lz4)  80 u64 payload bytes (stored)
    88 u64 raw bytes (decoded)     96 u64 record bytes (stride) 104 char[32] camera name
   136 u32 payload CRC32C         140 u32 CRC32C of header bytes [0, 140)

lz4 payloads of BayerRG8 frames (even width and height) are the four colour planes R (even
rows, even columns), G (even rows, odd columns), G (odd rows, even columns), B (odd rows, odd
columns), each width/2 x height/2, one after another, compressed as one LZ4 block. Other pixel
formats are compressed as they are.
"""

import numpy as np

from .crc32c import crc32c, crc32c_large, crc32c_rows

MAGIC = b"HSCANREC"
FORMAT_VERSION = 1
HEADER_BYTES = 512
RECORD_ALIGN = 4096
HEADER_CRC_AT = 140
PAYLOAD_CRC_AT = 136

PIXEL_FORMATS = ("Mono8", "BayerRG8", "RGB8")  # index = the header's pixel format code
STATUSES = ("ok", "missing_packets", "timeout", "corrupt", "late", "dropped")
CODECS = ("raw", "lz4")
LZ4_MAX_DECODED = (1 << 31) - 1  # python-lz4's uncompressed_size is a C int

# The header as a numpy record (little-endian, fixed offsets): view any 512 header bytes as it.
HEADER_DTYPE = np.dtype({
    "names": ["magic", "version", "header_bytes", "seq", "camera", "status", "frame_id",
              "camera_timestamp_ns", "host_timestamp_ns", "trigger_ns", "format", "width",
              "height", "codec", "payload_bytes", "raw_bytes", "record_bytes", "camera_name",
              "payload_crc", "header_crc"],
    "formats": ["S8", "<u4", "<u4", "<u8", "<u4", "<u4", "<u8", "<i8", "<i8", "<i8", "<u4",
                "<u4", "<u4", "<u4", "<u8", "<u8", "<u8", "S32", "<u4", "<u4"],
    "offsets": [0, 8, 12, 16, 24, 28, 32, 40, 48, 56, 64, 68, 72, 76, 80, 88, 96, 104, 136,
                140],
    "itemsize": HEADER_BYTES,
})


def record_bytes(payload_bytes):
    """Bytes a record with `payload_bytes` of payload takes on disk (header and padding)."""
    return (HEADER_BYTES + payload_bytes + RECORD_ALIGN - 1) // RECORD_ALIGN * RECORD_ALIGN


def bytes_per_pixel(pixel_format):
    return 3 if pixel_format == 2 else 1


def frame_shape(pixel_format, width, height):
    """numpy shape of a decoded frame: H x W (Mono8, BayerRG8) or H x W x 3 (RGB8)."""
    return (height, width, 3) if pixel_format == 2 else (height, width)


def _where(path, offset):
    return "%s @ %d" % (path, offset)


def check_header(raw, path, offset):
    """Checks 512 header bytes (uint8 array); returns the header as a dict of plain values.

    Raises ValueError("FILE @ OFFSET: FIELD: ...") on a missing magic, a CRC mismatch or a
    field out of range, like store::decodeHeader.
    """
    raw = np.asarray(raw, dtype=np.uint8)
    where = _where(path, offset)
    if raw.size < HEADER_BYTES:
        raise ValueError("%s: torn record: header: expected %d bytes (got %d before the end of "
                         "the file)" % (where, HEADER_BYTES, raw.size))
    h = raw[:HEADER_BYTES].view(HEADER_DTYPE)[0]
    if bytes(raw[:8]) != MAGIC:
        raise ValueError("%s: magic: expected 'HSCANREC' (got %r): not the start of a record"
                         % (where, bytes(raw[:8])))
    want = crc32c(raw[:HEADER_CRC_AT])
    if int(h["header_crc"]) != want:
        raise ValueError("%s: header CRC: expected 0x%08x (got 0x%08x)"
                         % (where, want, int(h["header_crc"])))
    return _fields(h, where)


def _fields(h, where):
    def bad(field, expected, got):
        raise ValueError("%s: %s: expected %s (got %s)" % (where, field, expected, got))

    if int(h["version"]) != FORMAT_VERSION:
        bad("version", FORMAT_VERSION, int(h["version"]))
    if int(h["header_bytes"]) != HEADER_BYTES:
        bad("header bytes", HEADER_BYTES, int(h["header_bytes"]))
    status, fmt, codec = int(h["status"]), int(h["format"]), int(h["codec"])
    if status >= len(STATUSES):
        bad("frame status", "0..%d" % (len(STATUSES) - 1), status)
    if fmt >= len(PIXEL_FORMATS):
        bad("pixel format", "0..%d" % (len(PIXEL_FORMATS) - 1), fmt)
    if codec >= len(CODECS):
        bad("codec", "0..%d" % (len(CODECS) - 1), codec)
    width, height = int(h["width"]), int(h["height"])
    raw_bytes, payload_bytes = int(h["raw_bytes"]), int(h["payload_bytes"])
    expect_raw = width * height * bytes_per_pixel(fmt)
    if raw_bytes != expect_raw:
        bad("raw bytes", "%d (width x height x bytes per pixel)" % expect_raw, raw_bytes)
    if int(h["record_bytes"]) != record_bytes(payload_bytes):
        bad("record bytes", record_bytes(payload_bytes), int(h["record_bytes"]))
    if codec == 0 and payload_bytes != raw_bytes:
        bad("payload bytes", "%d (raw codec)" % raw_bytes, payload_bytes)
    return {
        "seq": int(h["seq"]),
        "camera": int(h["camera"]),
        "camera_name": bytes(h["camera_name"]).split(b"\0", 1)[0].decode("utf-8", "replace"),
        "status": STATUSES[status],
        "frame_id": int(h["frame_id"]),
        "camera_timestamp_ns": int(h["camera_timestamp_ns"]),
        "host_timestamp_ns": int(h["host_timestamp_ns"]),
        "trigger_ns": int(h["trigger_ns"]),
        "format": PIXEL_FORMATS[fmt],
        "width": width,
        "height": height,
        "codec": CODECS[codec],
        "payload_bytes": payload_bytes,
        "raw_bytes": raw_bytes,
        "record_bytes": int(h["record_bytes"]),
        "payload_crc": int(h["payload_crc"]),
    }


def check_headers(rows, paths, offsets):
    """Checks many headers at once (rows: N x 512 uint8); returns them as a HEADER_DTYPE array.

    Raises ValueError for the first bad one, as check_header does.
    """
    rows = np.asarray(rows, dtype=np.uint8)
    if rows.shape[0] == 0:
        return np.zeros(0, dtype=HEADER_DTYPE)
    magic_ok = (rows[:, :8] == np.frombuffer(MAGIC, np.uint8)).all(axis=1)
    heads = np.ascontiguousarray(rows).view(HEADER_DTYPE).reshape(-1)
    crc_ok = crc32c_rows(rows[:, :HEADER_CRC_AT]) == heads["header_crc"]
    bad = np.flatnonzero(~(magic_ok & crc_ok))
    if bad.size:
        i = int(bad[0])
        check_header(rows[i], paths[i], offsets[i])  # raises with the field named
    for i in range(rows.shape[0]):
        _fields(heads[i], _where(paths[i], offsets[i]))
    return heads


def merge_bayer_planes(planes, width, height):
    """The mosaic (H x W uint8) from its four concatenated colour planes R, Gr, Gb, B."""
    p = np.asarray(planes, dtype=np.uint8).reshape(4, height // 2, width // 2)
    out = np.empty((height, width), dtype=np.uint8)
    out[0::2, 0::2] = p[0]
    out[0::2, 1::2] = p[1]
    out[1::2, 0::2] = p[2]
    out[1::2, 1::2] = p[3]
    return out


def split_bayer_planes(mosaic):
    """The four colour planes R, Gr, Gb, B of a mosaic, concatenated (the lz4 codec's input)."""
    m = np.asarray(mosaic, dtype=np.uint8)
    return np.concatenate([m[0::2, 0::2].ravel(), m[0::2, 1::2].ravel(),
                           m[1::2, 0::2].ravel(), m[1::2, 1::2].ravel()])


def uses_planes(header):
    return header["format"] == "BayerRG8" and header["width"] % 2 == 0 and \
        header["height"] % 2 == 0


def check_payload(header, payload, path, offset):
    """Compares the payload's CRC32C with the header's (verify=True, the reader's default).

    Raises ValueError("FILE @ OFFSET: payload_crc: expected 0x... (got 0x... over N bytes)"):
    expected is the header's, got the CRC32C of the payload bytes on disk."""
    got = crc32c_large(payload)
    if got != header["payload_crc"]:
        raise ValueError("%s: payload_crc: expected 0x%08x (got 0x%08x over the %d payload "
                         "bytes): the record is corrupt"
                         % (_where(path, offset), header["payload_crc"], got, len(payload)))


def lz4_max_decoded(payload_bytes):
    """An upper bound of what an LZ4 block of `payload_bytes` can decode to: a match grows by
    at most 255 bytes per input byte."""
    return 255 * payload_bytes + 1024


def decode_payload(header, payload, path, offset):
    """The frame (numpy array shaped by frame_shape) from a record's payload.

    Raw payloads come back as views of `payload` (no copy: a memmap stays a memmap); lz4
    payloads are decoded with python3-lz4 and, for BayerRG8, merged back from their planes.
    """
    shape = frame_shape(PIXEL_FORMATS.index(header["format"]), header["width"],
                        header["height"])
    if header["codec"] == "raw":
        return payload[: header["raw_bytes"]].reshape(shape)
    try:
        import lz4.block
    except ImportError as e:
        raise ImportError("handscan: lz4 records need python-lz4 (Debian: python3-lz4)") from e
    if header["raw_bytes"] > min(lz4_max_decoded(len(payload)), LZ4_MAX_DECODED):
        raise ValueError("%s: raw bytes: expected at most %d (what %d bytes of lz4 can decode "
                         "to) (got %d)" % (_where(path, offset),
                                           min(lz4_max_decoded(len(payload)), LZ4_MAX_DECODED),
                                           len(payload), header["raw_bytes"]))
    try:
        data = lz4.block.decompress(payload.tobytes() if isinstance(payload, np.ndarray)
                                    else bytes(payload),
                                    uncompressed_size=header["raw_bytes"],
                                    return_bytearray=True)
    except (lz4.block.LZ4BlockError, OverflowError, MemoryError) as e:
        raise ValueError("%s: lz4 payload: does not decode to %d bytes (%s)"
                         % (_where(path, offset), header["raw_bytes"], e)) from None
    if len(data) != header["raw_bytes"]:
        raise ValueError("%s: lz4 payload: decodes to %d bytes, expected %d"
                         % (_where(path, offset), len(data), header["raw_bytes"]))
    pixels = np.frombuffer(data, dtype=np.uint8)
    if uses_planes(header):
        return merge_bayer_planes(pixels, header["width"], header["height"])
    return pixels.reshape(shape)


def encode_header(fields):
    """512 header bytes from a dict like check_header's result (CRC filled in); for tests and
    tools that write stores from Python."""
    h = np.zeros(1, dtype=HEADER_DTYPE)
    h["magic"] = MAGIC
    h["version"] = FORMAT_VERSION
    h["header_bytes"] = HEADER_BYTES
    for key in ("seq", "camera", "frame_id", "camera_timestamp_ns", "host_timestamp_ns",
                "trigger_ns", "width", "height", "payload_bytes", "raw_bytes", "payload_crc"):
        h[key] = fields.get(key, 0)
    h["status"] = STATUSES.index(fields.get("status", "ok"))
    h["format"] = PIXEL_FORMATS.index(fields.get("format", "BayerRG8"))
    h["codec"] = CODECS.index(fields.get("codec", "raw"))
    h["record_bytes"] = fields.get("record_bytes", record_bytes(int(fields["payload_bytes"])))
    h["camera_name"] = fields.get("camera_name", "").encode()[:31]
    raw = h.view(np.uint8).copy()
    raw[HEADER_CRC_AT:HEADER_CRC_AT + 4] = np.frombuffer(
        np.uint32(crc32c(raw[:HEADER_CRC_AT])).astype("<u4").tobytes(), np.uint8)
    return raw
