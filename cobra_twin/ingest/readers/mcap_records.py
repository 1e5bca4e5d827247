"""Tolerant MCAP record parsing: plain ``struct`` over bytes, every length checked.

The mcap package's readers stop at the first bad record; ingest must read past it,
so it parses records itself (format: https://mcap.dev/spec) and knows the file offset
of every message, which the image index needs to fetch one frame again.
"""

from __future__ import annotations

import struct
import zlib
from typing import Any, NamedTuple

import numpy as np

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
KNOWN_OPS = frozenset(range(0x01, 0x10))

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MSG_HDR = struct.Struct("<HIQQ")
_CHUNK_HDR = struct.Struct("<QQQI")
_REC_HDR = struct.Struct("<BQ")


class ParseError(Exception):
    """A record's bytes do not parse (internal to the MCAP reader)."""


class SchemaRec(NamedTuple):
    id: int
    name: str
    encoding: str
    data: bytes


class ChannelRec(NamedTuple):
    id: int
    schema_id: int
    topic: str
    message_encoding: str


class ChunkRec(NamedTuple):
    start_ns: int
    end_ns: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records: memoryview


class Cursor:
    """Bounds-checked little-endian reader over a buffer."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: bytes | memoryview, pos: int = 0, end: int | None = None) -> None:
        self.buf = buf
        self.pos = pos
        self.end = len(buf) if end is None else end

    def _need(self, n: int) -> None:
        if n < 0 or self.pos + n > self.end:
            raise ParseError(f"record field runs past its end ({n} bytes at {self.pos})")

    def u16(self) -> int:
        self._need(2)
        (v,) = _U16.unpack_from(self.buf, self.pos)
        self.pos += 2
        return int(v)

    def u32(self) -> int:
        self._need(4)
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(v)

    def u64(self) -> int:
        self._need(8)
        (v,) = _U64.unpack_from(self.buf, self.pos)
        self.pos += 8
        return int(v)

    def raw(self, n: int) -> memoryview:
        self._need(n)
        out = memoryview(self.buf)[self.pos : self.pos + n]
        self.pos += n
        return out

    def string(self) -> str:
        try:
            return bytes(self.raw(self.u32())).decode("utf-8")
        except UnicodeDecodeError as err:
            raise ParseError("string field is not UTF-8") from err

    def str_map(self) -> dict[str, str]:
        size = self.u32()
        stop = self.pos + size
        if stop > self.end:
            raise ParseError("map field runs past its record")
        out: dict[str, str] = {}
        while self.pos < stop:
            key = self.string()
            out[key] = self.string()
        return out


def parse_schema(body: memoryview) -> SchemaRec:
    c = Cursor(body)
    sid = c.u16()
    name = c.string()
    enc = c.string()
    data = bytes(c.raw(c.u32()))
    return SchemaRec(sid, name, enc, data)


def parse_channel(body: memoryview) -> ChannelRec:
    c = Cursor(body)
    cid = c.u16()
    sid = c.u16()
    topic = c.string()
    enc = c.string()
    c.str_map()
    return ChannelRec(cid, sid, topic, enc)


def parse_message_header(body: memoryview) -> tuple[int, int]:
    """``(channel_id, log_time_ns)`` of a Message record body (data starts at byte 22)."""
    if len(body) < _MSG_HDR.size:
        raise ParseError("message record shorter than its header")
    cid, _seq, log_t, _pub = _MSG_HDR.unpack_from(body, 0)
    return int(cid), int(log_t)


def parse_chunk(body: memoryview) -> ChunkRec:
    c = Cursor(body)
    start, end, usize, crc = c.u64(), c.u64(), c.u64(), c.u32()
    comp = c.string()
    recs = c.raw(c.u64())
    return ChunkRec(start, end, usize, crc, comp, recs)


def decompress_chunk(chunk: ChunkRec, check_crc: bool = True) -> bytes | memoryview:
    """The chunk's records, decompressed; raises ParseError on codec or CRC failure."""
    try:
        if chunk.compression == "":
            data: bytes | memoryview = chunk.records
        elif chunk.compression == "zstd":
            data = _zstd_decompress(bytes(chunk.records), chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame

            data = lz4.frame.decompress(bytes(chunk.records))
        else:
            raise ParseError(f"unknown chunk compression {chunk.compression!r}")
    except ParseError:
        raise
    except Exception as err:  # codec errors come in many types
        raise ParseError(f"{chunk.compression} decompression failed ({type(err).__name__})") from err
    if len(data) != chunk.uncompressed_size:
        raise ParseError(
            f"chunk decompressed to {len(data)} bytes, header says {chunk.uncompressed_size}"
        )
    if check_crc and chunk.uncompressed_crc != 0:
        crc = zlib.crc32(data)
        if crc != chunk.uncompressed_crc:
            raise ParseError(
                f"chunk CRC mismatch (stored {chunk.uncompressed_crc:#010x}, computed {crc:#010x})"
            )
    return data


def _zstd_decompress(data: bytes, size: int) -> bytes:
    try:
        import zstandard

        return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=size))
    except ImportError:
        from backports import zstd  # type: ignore[import-not-found,unused-ignore]

        return bytes(zstd.decompress(data))


def parse_message_index(body: memoryview) -> tuple[int, list[int]]:
    """``(channel_id, log times)`` of a MessageIndex record."""
    c = Cursor(body)
    cid = c.u16()
    size = c.u32()
    raw = c.raw(size)
    times = [int(v) for v in struct.unpack_from(f"<{size // 16 * 2}Q", raw, 0)[0::2]]
    return cid, times


def parse_message_index_offsets(body: memoryview) -> tuple[int, Any]:
    """``(channel_id, record offsets (n,) int64)`` of a MessageIndex record: where each of the
    channel's message records starts inside the chunk's decompressed records."""
    c = Cursor(body)
    cid = c.u16()
    size = c.u32()
    if size % 16:
        raise ParseError(f"message index of channel {cid}: {size} bytes is not a whole number of entries")
    pairs = np.frombuffer(c.raw(size), dtype="<u8").reshape(-1, 2)
    return cid, pairs[:, 1].astype(np.int64)


def parse_statistics(body: memoryview) -> dict[int, int]:
    """Per-channel message counts of a Statistics record."""
    c = Cursor(body)
    c.u64()  # message count
    c.u16()  # schema count
    c.u32()  # channel count
    c.u32()  # attachment count
    c.u32()  # metadata count
    c.u32()  # chunk count
    c.u64()  # start
    c.u64()  # end
    size = c.u32()
    stop = c.pos + size
    out: dict[int, int] = {}
    while c.pos < stop:
        cid = c.u16()
        out[cid] = c.u64()
    return out


def parse_chunk_index_offset(body: memoryview) -> tuple[int, int, int]:
    """``(chunk_start_offset, start_ns, end_ns)`` of a ChunkIndex record."""
    c = Cursor(body)
    start, end, offset = c.u64(), c.u64(), c.u64()
    return offset, start, end


def parse_chunk_index_span(body: memoryview) -> tuple[int, int]:
    """``(chunk_start_offset, chunk_length)`` of a ChunkIndex record (length of the whole record)."""
    c = Cursor(body)
    c.u64(), c.u64()
    return c.u64(), c.u64()


def parse_metadata(body: memoryview) -> tuple[str, dict[str, str]]:
    c = Cursor(body)
    name = c.string()
    return name, c.str_map()


def iter_chunk_records(data: bytes | memoryview) -> list[tuple[int, int, int]]:
    """``(opcode, body_start, body_len)`` of every record inside a decompressed chunk.

    Stops quietly at the first record whose length runs past the chunk (the CRC check,
    where present, has already vouched for the bytes).
    """
    out: list[tuple[int, int, int]] = []
    pos, n = 0, len(data)
    unpack = _REC_HDR.unpack_from
    while pos + 9 <= n:
        op, length = unpack(data, pos)
        start = pos + 9
        if start + length > n:
            break
        out.append((op, start, length))
        pos = start + length
    return out


def partial_decompress(compression: str, data: bytes) -> bytes:
    """As much of a truncated chunk's records as the codec can recover (no CRC check)."""
    try:
        if compression == "":
            return data
        if compression == "zstd":
            import zstandard

            return bytes(zstandard.ZstdDecompressor().decompressobj().decompress(data))
        if compression == "lz4":
            import lz4.frame

            return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data))
    except Exception as err:  # codec errors come in many types
        raise ParseError(f"partial {compression} decompression failed") from err
    raise ParseError(f"unknown chunk compression {compression!r}")
