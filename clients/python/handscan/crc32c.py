"""CRC32C (Castagnoli, reflected polynomial 0x82F63B78), as the session store uses it.

The same checksum as ``store::crc32c`` in ``store/record.cpp`` (and iSCSI, ext4, Btrfs):
initial value 0xFFFFFFFF, final XOR 0xFFFFFFFF; ``crc32c(b"123456789") == 0xE3069283``.

Three ways in, all pure numpy (no compiled extension needed):

* ``crc32c(data)``: table-driven, one byte per step; for short inputs (a 140-byte header).
* ``crc32c_rows(rows)``: one CRC per row of a 2-D uint8 array, vectorised across the rows
  (every record header of a segment in one pass).
* ``crc32c_large(data)``: long inputs (payloads): 64-byte lanes computed side by side, joined
  with the linear map "append L zero bytes" (CRC is linear over GF(2)). The slow path behind
  ``verify=True``: a few ms for a 320x240 frame, ~15-30 ms for 1600x1200.
"""

import numpy as np

_POLY = 0x82F63B78


def _make_table():
    t = np.arange(256, dtype=np.uint32)
    for _ in range(8):
        t = np.where(t & 1, (t >> 1) ^ np.uint32(_POLY), t >> 1).astype(np.uint32)
    return t


TABLE = _make_table()
_TABLE_LIST = [int(v) for v in TABLE]


def _as_bytes_array(data):
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    return np.frombuffer(memoryview(data).cast("B"), dtype=np.uint8)


def _register(data, crc):
    """The raw register after feeding `data` into register `crc` (no pre/post inversion)."""
    t = _TABLE_LIST
    for b in bytes(data):
        crc = t[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc


def crc32c(data, crc=0):
    """CRC32C of a bytes-like object or uint8 array; `crc` continues a previous result."""
    return _register(_as_bytes_array(data).tobytes(), crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def _registers_rows(rows, init):
    """Raw registers of every row of a 2-D uint8 array, each starting from `init` (array)."""
    reg = np.array(init, dtype=np.uint32, copy=True)
    table = TABLE
    for i in range(rows.shape[1]):
        reg = table[(reg ^ rows[:, i]) & 0xFF] ^ (reg >> 8)
    return reg


def crc32c_rows(rows):
    """CRC32C of every row of a 2-D uint8 array, as a uint32 array."""
    rows = np.asarray(rows, dtype=np.uint8)
    if rows.ndim != 2:
        raise ValueError("crc32c_rows: expected a 2-D uint8 array (got %d-D)" % rows.ndim)
    init = np.full(rows.shape[0], 0xFFFFFFFF, dtype=np.uint32)
    return _registers_rows(rows, init) ^ np.uint32(0xFFFFFFFF)


_LANE = 64  # bytes per lane in crc32c_large
_BITS = ((np.arange(256, dtype=np.uint32)[:, None] >> np.arange(8, dtype=np.uint32)) & 1
         ).astype(bool)
_lane_operator = []  # cached images of e_0..e_31 under "feed _LANE zero bytes"


def _tables(image):
    """Byte tables (4 x 256) of the GF(2)-linear map whose images of e_0..e_31 are `image`."""
    return [np.bitwise_xor.reduce(np.where(_BITS, image[8 * j:8 * j + 8], np.uint32(0)),
                                  axis=1).astype(np.uint32) for j in range(4)]


def _apply(tables, x):
    t0, t1, t2, t3 = tables
    return t0[x & 0xFF] ^ t1[(x >> 8) & 0xFF] ^ t2[(x >> 16) & 0xFF] ^ t3[x >> 24]


def crc32c_large(data, crc=0):
    """CRC32C of a long bytes-like object or uint8 array, vectorised.

    The data is cut into lanes of 64 bytes whose registers are computed side by side, then
    joined pairwise in a tree: register(A + B) = Z_len(B)(register(A)) ^ register0(B), where
    Z_len is the linear map "feed len zero bytes" and register0 starts from 0. About 2 ms for
    a 320x240 frame and 15 ms for 1600x1200 here."""
    a = _as_bytes_array(data)
    lanes = a.size // _LANE
    if lanes < 8:
        return crc32c(a, crc)
    if not _lane_operator:
        basis = (np.uint32(1) << np.arange(32, dtype=np.uint32)).astype(np.uint32)
        _lane_operator.append(_registers_rows(np.zeros((32, _LANE), np.uint8), basis))
    init = np.zeros(lanes, dtype=np.uint32)
    init[0] = crc ^ 0xFFFFFFFF
    regs = _registers_rows(a[: lanes * _LANE].reshape(lanes, _LANE), init)
    # Zero registers in front change nothing (Z(0) = 0): pad to a power of two.
    size = 1 << (lanes - 1).bit_length()
    regs = np.concatenate([np.zeros(size - lanes, np.uint32), regs])
    image = _lane_operator[0]
    while regs.size > 1:
        tables = _tables(image)
        regs = _apply(tables, regs[0::2]) ^ regs[1::2]
        image = _apply(tables, image)  # the operator for blocks twice as long
    return _register(a[lanes * _LANE:].tobytes(), int(regs[0])) ^ 0xFFFFFFFF
