"""The ROS 1 bag record format (2.0): opcodes, header fields, record framing, chunk
decompression, the checks that tell a real record from stray bytes, and the scan for one.

Used by :mod:`cobra_twin.ingest.readers.rosbag1`, which turns these records into messages.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Iterator
from typing import BinaryIO, NamedTuple

MAGIC = b"#ROSBAG V2.0\n"
OP_MSG, OP_BAG_HEADER, OP_INDEX, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7
U32 = struct.Struct("<I")
_MAX_HEADER = 1 << 20
#: Fields a record of each opcode must carry, with their sizes (None: any size).
_REQUIRED: dict[int, dict[str, int | None]] = {
    OP_MSG: {"conn": 4, "time": 8},
    OP_BAG_HEADER: {"index_pos": 8},
    OP_INDEX: {"ver": 4, "conn": 4, "count": 4},
    OP_CHUNK: {"compression": None, "size": 4},
    OP_CHUNK_INFO: {"ver": 4, "chunk_pos": 8, "start_time": 8, "end_time": 8, "count": 4},
    OP_CONNECTION: {"conn": 4, "topic": None},
}
#: Records a resync may land on. Messages and connections are left out: an uncompressed
#: chunk holds them too, and landing there would read a chunk's inside as the top level.
RESYNC_OPS = frozenset({OP_BAG_HEADER, OP_INDEX, OP_CHUNK, OP_CHUNK_INFO})
_OP_FIELD = b"\x04\x00\x00\x00op="
_SCAN_BLOCK = 1 << 20
_SCAN_BACK = 256  # header fields that sort before "op" (the bag header's three) take ~60 bytes


class BagError(Exception):
    """Bytes that do not parse as bag records (internal)."""


class RecordHead(NamedTuple):
    """A top-level record's header fields and where its data lies in the file (bytes)."""

    hdr: dict[str, bytes]
    dstart: int
    dlen: int


def fields(raw: bytes | memoryview) -> dict[str, bytes]:
    """The ``name=value`` fields of a record header or connection header."""
    out: dict[str, bytes] = {}
    pos, n = 0, len(raw)
    while pos < n:
        if pos + 4 > n:
            raise BagError("header field length cut")
        (size,) = U32.unpack_from(raw, pos)
        pos += 4
        if pos + size > n:
            raise BagError("header field runs past its header")
        item = bytes(raw[pos : pos + size])
        pos += size
        name, sep, value = item.partition(b"=")
        if not sep:
            raise BagError("header field without '='")
        out[name.decode("ascii", "replace")] = value
    return out


def plausible(hdr: dict[str, bytes], dlen: int) -> bool:
    """Whether a parsed header is a record of a known opcode with the fields it needs."""
    op = opcode(hdr)
    need = _REQUIRED.get(op)
    if need is None or any(k not in hdr or (n is not None and len(hdr[k]) != n) for k, n in need.items()):
        return False
    if op in (OP_INDEX, OP_CHUNK_INFO):
        return dlen == (12 if op == OP_INDEX else 8) * u32(hdr["count"])
    return True


def opcode(hdr: dict[str, bytes]) -> int:
    """The record's ``op`` field; 0xFF when it has none of one byte."""
    v = hdr.get("op", b"")
    return v[0] if len(v) == 1 else 0xFF


def u32(v: bytes) -> int:
    if len(v) != 4:
        raise BagError("u32 field of wrong size")
    return int(U32.unpack(v)[0])


def u64(v: bytes) -> int:
    return int(struct.unpack("<Q", v)[0])


def time_ns(v: bytes) -> int:
    """A ROS 1 time field (u32 sec, u32 nsec) in ns."""
    if len(v) != 8:
        raise BagError("time field of wrong size")
    sec, nsec = struct.unpack("<II", v)
    return int(sec) * 1_000_000_000 + int(nsec)


def index_times(raw: bytes) -> list[int]:
    """The message stamps (ns) an index record's data lists, 12 bytes per entry."""
    return [time_ns(raw[k : k + 8]) for k in range(0, len(raw) - 11, 12)]


def records(buf: bytes | memoryview, pos: int = 0) -> Iterator[tuple[int, dict[str, bytes], int, int]]:
    """``(record start, header fields, data start, data length)`` of complete records."""
    n = len(buf)
    while pos + 4 <= n:
        (hlen,) = U32.unpack_from(buf, pos)
        if pos + 4 + hlen + 4 > n:
            return
        (dlen,) = U32.unpack_from(buf, pos + 4 + hlen)
        dstart = pos + 8 + hlen
        if dstart + dlen > n:
            return
        try:
            head = fields(buf[pos + 4 : pos + 4 + hlen])
        except BagError:
            head = {}  # op 0xFF, which callers skip: the record's extent is still readable
        yield pos, head, dstart, dlen
        pos = dstart + dlen


def decompress(compression: str, data: bytes, size: int | None, partial: bool = False) -> bytes:
    """A chunk's records; ``partial`` recovers what a cut stream still holds."""
    try:
        if compression == "none":
            out = data
        elif compression == "bz2":
            out = bz2.BZ2Decompressor().decompress(data) if partial else bz2.decompress(data)
        elif compression == "lz4":
            import lz4.frame

            out = (lz4.frame.LZ4FrameDecompressor().decompress(data) if partial
                   else lz4.frame.decompress(data))
        else:
            raise BagError(f"unknown chunk compression {compression!r}")
    except BagError:
        raise
    except Exception as err:  # codec errors come in many types (bz2: OSError on a bad CRC)
        raise BagError(f"{compression} chunk does not decompress ({type(err).__name__}: {err})") from err
    if not partial and size is not None and len(out) != size:
        raise BagError(f"chunk decompressed to {len(out)} bytes, header says {size}")
    return out


class BagFile:
    """Top-level records of an open bag file, read at given offsets or found by scanning.

    ``size`` is the file's length in bytes; the caller owns (and closes) ``f``.
    """

    def __init__(self, f: BinaryIO, size: int) -> None:
        self._f = f
        self._size = size

    def data(self, start: int, length: int) -> bytes:
        self._f.seek(start)
        return self._f.read(length)

    def header(self, pos: int) -> RecordHead | None:
        """The record at ``pos``; None when its header does not parse or it runs past the file."""
        if pos + 8 > self._size:
            return None
        self._f.seek(pos)
        (hlen,) = U32.unpack(self._f.read(4))
        if pos + 8 + hlen > self._size or hlen > _MAX_HEADER:
            return None
        head = self._f.read(hlen)
        (dlen,) = U32.unpack(self._f.read(4))
        if pos + 8 + hlen + dlen > self._size:
            return None
        try:
            return RecordHead(fields(head), pos + 8 + hlen, dlen)
        except BagError:
            return None

    def scan(self, start: int, ops: frozenset[int]) -> int | None:
        """The first offset from ``start`` where a plausible record of one of ``ops`` begins.

        Every record header holds an ``op`` field, found with ``bytes.find``; the record
        starts at most ``_SCAN_BACK`` bytes before it.
        """
        base = start
        while base < self._size:
            lo = max(start, base - _SCAN_BACK - 4)
            self._f.seek(lo)
            block = self._f.read(base + _SCAN_BLOCK + 8 - lo)
            i = block.find(_OP_FIELD, base - lo)
            while i != -1 and i < base - lo + _SCAN_BLOCK:
                if i + 7 < len(block) and block[i + 7] in ops:
                    for s in range(i - 4, max(i - 5 - _SCAN_BACK, -1), -1):
                        if self._record_at(lo + s, lo + i, ops):
                            return lo + s
                i = block.find(_OP_FIELD, i + 1)
            base += _SCAN_BLOCK
        return None

    def _record_at(self, pos: int, op_at: int, ops: frozenset[int]) -> bool:
        """Whether a plausible record of one of ``ops`` starts at ``pos`` with its ``op``
        field at ``op_at``."""
        self._f.seek(pos)
        (hlen,) = U32.unpack(self._f.read(4))
        if not op_at + 8 <= pos + 4 + hlen <= pos + 4 + _MAX_HEADER:
            return False
        head = self.header(pos)
        if head is None or opcode(head.hdr) not in ops or not plausible(head.hdr, head.dlen):
            return False
        return opcode(head.hdr) != OP_CHUNK or head.hdr["compression"] in (b"none", b"bz2", b"lz4")

    def indexes_chunk(self, chunk: int, index: RecordHead) -> bool:
        """Whether the index record ``index`` lists the messages of the chunk at ``chunk``."""
        head = self.header(chunk) if chunk >= 0 else None
        if head is None:
            return False
        raw = self.data(index.dstart, index.dlen)
        try:
            data = decompress(head.hdr.get("compression", b"").decode("ascii", "replace"),
                              self.data(head.dstart, head.dlen), None)
            times = index_times(raw)
            got = [time_ns(h["time"]) for _p, h, _ds, _dl in records(data)
                   if opcode(h) == OP_MSG and h.get("conn") == index.hdr["conn"]]
        except (BagError, KeyError):
            return False
        return sorted(got) == sorted(times)
