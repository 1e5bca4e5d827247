"""ROS 1 bags (format 2.0; plain, bz2 or lz4 chunks), read record by record.

rosbags' reader needs the index section at the end of the bag, which a recorder killed
mid-trial never writes (``.bag.active``), and stops at the first bad chunk; this walker
reads every chunk in file order instead, checks bz2's block CRCs, salvages the complete
messages of a cut last chunk and reports, per topic, what the index records after a
dropped chunk say it held. A record header damaged mid-file is resynchronised on: the
next chunk the index section lists, or else the next offset that parses as a top-level
record. Decoders are built per connection from the definition stored
in the bag; types it refers to without defining (the legacy ``roslib/Header`` of old
bags, which makes rosbags' AnyReader fail) come from the Noetic default store.
"""

from __future__ import annotations

import bz2
import struct
from bisect import bisect_right
from collections.abc import Generator, Iterator, Mapping
from pathlib import Path
from typing import BinaryIO, NamedTuple

import pandas as pd

from cobra_twin.errors import IngestError
from cobra_twin.ingest.decode import normalize_type
from cobra_twin.ingest.readers.base import Channel, Loss, RawMessage
from cobra_twin.ingest.typestores import DecoderUnavailable, make_decoder

MAGIC = b"#ROSBAG V2.0\n"
OP_MSG, OP_BAG_HEADER, OP_INDEX, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7
_LEGACY = {"roslib/Header": "std_msgs/Header"}
_U32 = struct.Struct("<I")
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
_RESYNC_OPS = frozenset({OP_BAG_HEADER, OP_INDEX, OP_CHUNK, OP_CHUNK_INFO})
_OP_FIELD = b"\x04\x00\x00\x00op="
_SCAN_BLOCK = 1 << 20
_SCAN_BACK = 256  # header fields that sort before "op" (the bag header's three) take ~60 bytes


class BagError(Exception):
    """Bytes that do not parse as bag records (internal)."""


def fields(raw: bytes | memoryview) -> dict[str, bytes]:
    """The ``name=value`` fields of a record header or connection header."""
    out: dict[str, bytes] = {}
    pos, n = 0, len(raw)
    while pos < n:
        if pos + 4 > n:
            raise BagError("header field length cut")
        (size,) = _U32.unpack_from(raw, pos)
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


class _Failed(NamedTuple):
    """A chunk (or record) that could not be read, waiting for the index records after it."""

    pos: int
    reason: str


class _ChunkInfo(NamedTuple):
    """What the index section says one chunk holds: its time span (ns), messages per connection."""

    start_ns: int
    end_ns: int
    counts: dict[int, int]


def _plausible(hdr: dict[str, bytes], dlen: int) -> bool:
    """Whether a parsed header is a record of a known opcode with the fields it needs."""
    op = _op(hdr)
    need = _REQUIRED.get(op)
    if need is None or any(k not in hdr or (n is not None and len(hdr[k]) != n) for k, n in need.items()):
        return False
    if op in (OP_INDEX, OP_CHUNK_INFO):
        return dlen == (12 if op == OP_INDEX else 8) * _u32(hdr["count"])
    return True


def _op(hdr: dict[str, bytes]) -> int:
    v = hdr.get("op", b"")
    return v[0] if len(v) == 1 else 0xFF


def _u32(v: bytes) -> int:
    if len(v) != 4:
        raise BagError("u32 field of wrong size")
    return int(_U32.unpack(v)[0])


def _u64(v: bytes) -> int:
    return int(struct.unpack("<Q", v)[0])


def _time(v: bytes) -> int:
    if len(v) != 8:
        raise BagError("time field of wrong size")
    sec, nsec = struct.unpack("<II", v)
    return int(sec) * 1_000_000_000 + int(nsec)


def records(buf: bytes | memoryview, pos: int = 0) -> Iterator[tuple[int, dict[str, bytes], int, int]]:
    """``(record start, header fields, data start, data length)`` of complete records."""
    n = len(buf)
    while pos + 4 <= n:
        (hlen,) = _U32.unpack_from(buf, pos)
        if pos + 4 + hlen + 4 > n:
            return
        (dlen,) = _U32.unpack_from(buf, pos + 4 + hlen)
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


class Rosbag1Source:
    """One ROS 1 ``.bag`` file as a LogSource; refs are (chunk position, offset, length)."""

    format = "ros1"

    def __init__(self, path: Path, topic_types: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        try:
            self._f: BinaryIO = open(self.path, "rb")  # noqa: SIM115 - closed in close()
        except OSError as err:
            raise IngestError(f"{self.path}: cannot open ({err.strerror})") from err
        self._size = self.path.stat().st_size
        if self._f.read(len(MAGIC)) != MAGIC:
            self._f.close()
            raise IngestError(f"{self.path}: not a ROS 1 bag (no '#ROSBAG V2.0' line at the start)")
        self._channels: dict[int, Channel] = {}
        self._notes: list[str] = []
        self._losses: list[Loss] = []
        self._declared: dict[int, int] = {}
        self._seen: dict[int, int] = {}
        self._index_pos = 0
        self._chunk_infos: dict[int, _ChunkInfo] = {}
        self._chunk_starts: list[int] = []  # chunk offsets the index lists, ascending
        self._read_index_section()

    def _read_index_section(self) -> None:
        """Connections and chunk counts from the index at the end, when the bag has one.

        Connection records are also in the chunks, but a chunk lost to damage would take
        them along and orphan every later message of its connections.
        """
        head = self._read_header(len(MAGIC))
        if head is None or _op(head[0]) != OP_BAG_HEADER:
            return
        self._bag_header(head[0])
        pos = self._index_pos
        if not len(MAGIC) < pos < self._size:
            return
        while pos + 8 <= self._size:
            rec = self._read_header(pos)
            if rec is None:
                found = self._scan(pos + 1, _RESYNC_OPS | {OP_CONNECTION})
                self._notes.append(f"index section: record at byte {pos} unreadable; "
                                   + (f"resumed at byte {found}" if found else "the rest ignored"))
                if found is None:
                    break
                pos = found
                continue
            hdr, ds, dl = rec
            if _op(hdr) == OP_CONNECTION:
                self._connection(hdr, self._data(ds, dl))
            elif _op(hdr) == OP_CHUNK_INFO and _plausible(hdr, dl):
                self._chunk_infos[_u64(hdr["chunk_pos"])] = _ChunkInfo(
                    _time(hdr["start_time"]), _time(hdr["end_time"]),
                    {int(c): int(k) for c, k in struct.iter_unpack("<II", self._data(ds, dl))})
            pos = ds + dl
        listed = head[0].get("chunk_count", b"")
        if len(listed) == 4 and len(self._chunk_infos) == _u32(listed):  # else it misses chunks
            self._chunk_starts = sorted(p for p in self._chunk_infos if len(MAGIC) < p < self._index_pos)

    # -- protocol --------------------------------------------------------------------------

    @property
    def channels(self) -> Mapping[int, Channel]:
        return self._channels

    def metadata(self) -> dict[str, str]:
        return {}

    def direct_tables(self) -> dict[str, tuple[str, pd.DataFrame]]:
        return {}

    def losses(self) -> list[Loss]:
        return list(self._losses)

    def notes(self) -> list[str]:
        return list(self._notes)

    def close(self) -> None:
        self._f.close()

    def messages(self) -> Iterator[RawMessage]:
        pos = len(MAGIC)
        pending: _Failed | None = None
        per_conn: dict[int, list[int]] = {}
        last_good = -1  # start of the last chunk read whole
        while pos + 4 <= self._size:
            head = self._read_header(pos)
            limit = self._limit(pos)
            if head is None or not _plausible(head[0], head[2]) or head[1] + head[2] > limit:
                self._flush(pending, per_conn)
                jump = self._resync(pos, head, limit, pending is not None, last_good)
                pending, per_conn = None, {}
                if jump is None:
                    yield from self._cut(pos)
                    return
                pos, pending = jump
                continue
            hdr, dstart, dlen = head
            op = _op(hdr)
            end = dstart + dlen
            if op != OP_INDEX:
                self._flush(pending, per_conn)
                pending, per_conn = None, {}
            if op == OP_BAG_HEADER:
                self._bag_header(hdr)
            elif op == OP_CHUNK:
                pending = yield from self._chunk(pos, hdr, dstart, dlen)
                last_good = pos if pending is None else last_good
            elif op == OP_INDEX and pending is not None:
                self._index(hdr, dstart, dlen, per_conn)
            elif op == OP_CONNECTION:
                self._connection(hdr, self._data(dstart, dlen))
            elif op == OP_CHUNK_INFO:
                self._chunk_info(self._data(dstart, dlen))
            elif op == OP_MSG:  # a message outside chunks (not written by rosbag, but legal)
                yield from self._message(hdr, memoryview(self._data(dstart, dlen)), (-1, dstart, dlen))
            pos = end
        self._flush(pending, per_conn)
        if self._index_pos == 0 or pos < self._index_pos:
            self._losses.append(Loss("*", -1, None, None, "bag has no index section (recording "
                                     "not closed?): read by chunks; later messages, if any, lost"))
        self._residual()

    # -- records ---------------------------------------------------------------------------

    def _data(self, start: int, length: int) -> bytes:
        self._f.seek(start)
        return self._f.read(length)

    def _read_header(self, pos: int) -> tuple[dict[str, bytes], int, int] | None:
        if pos + 8 > self._size:
            return None
        self._f.seek(pos)
        (hlen,) = _U32.unpack(self._f.read(4))
        if pos + 8 + hlen > self._size or hlen > _MAX_HEADER:
            return None
        head = self._f.read(hlen)
        (dlen,) = _U32.unpack(self._f.read(4))
        if pos + 8 + hlen + dlen > self._size:
            return None
        try:
            return fields(head), pos + 8 + hlen, dlen
        except BagError:
            return None

    def _limit(self, pos: int) -> int:
        """Where a record at ``pos`` must end: at the next chunk the index lists (or the
        index section), or at the end of the file when there is no index to say."""
        if not self._chunk_starts or pos >= self._index_pos:
            return self._size
        k = bisect_right(self._chunk_starts, pos)
        return self._chunk_starts[k] if k < len(self._chunk_starts) else self._index_pos

    def _resync(self, pos: int, head: tuple[dict[str, bytes], int, int] | None, limit: int,
                after_failed: bool, last_good: int) -> tuple[int, _Failed | None] | None:
        """Where to read on after the unusable record at ``pos``, and the lost chunk that
        the index records found there count, if any; None when nothing readable follows
        (the bag is cut inside this record)."""
        what = ("header unreadable" if head is None else f"header of op {_op(head[0])} malformed"
                if not _plausible(head[0], head[2]) else "record runs past the next chunk the index lists")
        if self._chunk_starts and pos < self._index_pos:
            is_chunk = pos in self._chunk_infos
            reason = (f"{'chunk' if is_chunk else 'record'} at byte {pos}: {what}; bytes {pos}..{limit} "
                      f"skipped to the {'next chunk' if limit < self._index_pos else 'index section'}"
                      f" the bag's index lists")
            if is_chunk:
                return limit, _Failed(pos, reason)
            self._losses.append(Loss("*", -1, None, None, f"{reason} (no chunk among them)"))
            return limit, None
        if head is not None:  # only the fields are bad: the lengths still frame the record
            nxt, how = head[1] + head[2], "its lengths"
        else:
            ops = _RESYNC_OPS | {OP_CONNECTION} if 0 < self._index_pos <= pos else _RESYNC_OPS
            found = self._scan(pos + 1, ops)
            if found is None:
                return None
            nxt, how = found, "scanning"
        reason = f"record at byte {pos}: {what}; bytes {pos}..{nxt} skipped (next record found by {how})"
        after = self._read_header(nxt)
        if after is not None and _op(after[0]) == OP_INDEX and _plausible(after[0], after[2]) and (
                after_failed or not self._indexes_chunk(last_good, after)):
            return nxt, _Failed(pos, f"{reason}; the index records there count a lost chunk")
        self._losses.append(Loss("*", -1, None, None, reason))
        return nxt, None

    def _scan(self, start: int, ops: frozenset[int]) -> int | None:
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
        (hlen,) = _U32.unpack(self._f.read(4))
        if not op_at + 8 <= pos + 4 + hlen <= pos + 4 + _MAX_HEADER:
            return False
        head = self._read_header(pos)
        if head is None or _op(head[0]) not in ops or not _plausible(head[0], head[2]):
            return False
        return _op(head[0]) != OP_CHUNK or head[0]["compression"] in (b"none", b"bz2", b"lz4")

    def _indexes_chunk(self, chunk: int, index: tuple[dict[str, bytes], int, int]) -> bool:
        """Whether the index record ``index`` lists the messages of the chunk at ``chunk``."""
        head = self._read_header(chunk) if chunk >= 0 else None
        if head is None:
            return False
        hdr, ds, dl = index
        raw = self._data(ds, dl)
        try:
            data = decompress(head[0].get("compression", b"").decode("ascii", "replace"),
                              self._data(head[1], head[2]), None)
            times = [_time(raw[k : k + 8]) for k in range(0, dl - 11, 12)]
            got = [_time(h["time"]) for _p, h, _ds, _dl in records(data)
                   if _op(h) == OP_MSG and h.get("conn") == hdr["conn"]]
        except (BagError, KeyError):
            return False
        return sorted(got) == sorted(times)

    def _bag_header(self, hdr: dict[str, bytes]) -> None:
        try:
            self._index_pos = struct.unpack("<Q", hdr.get("index_pos", b"\0" * 8))[0]
        except struct.error:
            self._index_pos = 0

    def _chunk(self, pos: int, hdr: dict[str, bytes], dstart: int, dlen: int
               ) -> Generator[RawMessage, None, _Failed | None]:
        comp = hdr.get("compression", b"none").decode("ascii", "replace")
        try:
            size = _u32(hdr["size"]) if "size" in hdr else None
            data = decompress(comp, self._data(dstart, dlen), size)
        except BagError as err:
            return _Failed(pos, f"chunk at byte {pos}: {err}")
        yield from self._chunk_records(pos, data)
        return None

    def _chunk_records(self, pos: int, data: bytes) -> Iterator[RawMessage]:
        view = memoryview(data)
        try:
            for _rpos, hdr, ds, dl in records(view):
                op = _op(hdr)
                if op == OP_MSG:
                    yield from self._message(hdr, view[ds : ds + dl], (pos, ds, dl))
                elif op == OP_CONNECTION:
                    self._connection(hdr, bytes(view[ds : ds + dl]))
        except BagError as err:
            self._losses.append(Loss("*", -1, None, None, f"chunk at byte {pos}: record unreadable ({err})"))

    def _message(self, hdr: dict[str, bytes], data: memoryview, ref: tuple[int, int, int]
                 ) -> Iterator[RawMessage]:
        try:
            cid, t = _u32(hdr["conn"]), _time(hdr["time"])
        except (KeyError, BagError):
            self._losses.append(Loss("*", 1, None, None, "message record without conn/time"))
            return
        if cid not in self._channels:
            self._losses.append(Loss(f"<connection {cid}>", 1, t, t, "message before its connection record"))
            return
        self._seen[cid] = self._seen.get(cid, 0) + 1
        yield RawMessage(cid, t, data, ref)

    def _connection(self, hdr: dict[str, bytes], data: bytes) -> None:
        try:
            cid = _u32(hdr["conn"])
            info = fields(data)
        except (KeyError, BagError):
            self._notes.append("a connection record is unreadable")
            return
        if cid in self._channels:
            return
        topic = (info.get("topic") or hdr.get("topic", b"")).decode("utf-8", "replace")
        msgtype = normalize_type(info.get("type", b"").decode("utf-8", "replace"))
        text = info.get("message_definition", b"").decode("utf-8", "replace")
        legacy = any(f"MSG: {old}\n" in text for old in _LEGACY)
        for old, new in _LEGACY.items():
            text = text.replace(f"MSG: {old}\n", f"MSG: {new}\n")
        try:
            decode, notes = make_decoder(msgtype, "ros1", "ros1msg", text, "ros1_noetic")
            if legacy:
                notes.append("legacy roslib/Header definition read as std_msgs/Header")
            self._notes.extend(f"{topic}: {n}" for n in notes)
            self._channels[cid] = Channel(cid, topic, msgtype, "ros1", decode, None)
        except DecoderUnavailable as err:
            self._channels[cid] = Channel(cid, topic, msgtype, "ros1", None, str(err))

    def _index(self, hdr: dict[str, bytes], dstart: int, dlen: int, per_conn: dict[int, list[int]]) -> None:
        try:
            cid = _u32(hdr["conn"])
            raw = self._data(dstart, dlen)
            per_conn[cid] = [_time(raw[k : k + 8]) for k in range(0, len(raw) - 11, 12)]
        except (KeyError, BagError):
            pass

    def _chunk_info(self, data: bytes) -> None:
        for k in range(0, len(data) - 7, 8):
            cid, count = struct.unpack_from("<II", data, k)
            self._declared[cid] = self._declared.get(cid, 0) + int(count)

    def _flush(self, pending: _Failed | None, per_conn: dict[int, list[int]]) -> None:
        """Losses of a failed chunk: per connection, by the index records after it, else
        by the index section's chunk info."""
        if pending is None:
            return
        info = self._chunk_infos.get(pending.pos)
        if not per_conn and info is None:
            self._losses.append(Loss("*", -1, None, None, pending.reason))
            return
        for cid, times in per_conn.items():
            self._losses.append(Loss(self._topic(cid), len(times), min(times, default=None),
                                     max(times, default=None), pending.reason))
        if not per_conn and info is not None:
            for cid, n in info.counts.items():
                self._losses.append(Loss(self._topic(cid), n, info.start_ns, info.end_ns, pending.reason))

    def _topic(self, cid: int) -> str:
        return self._channels[cid].topic if cid in self._channels else f"<connection {cid}>"

    def _cut(self, pos: int) -> Iterator[RawMessage]:
        """The bag ends inside the record at ``pos``: salvage a cut chunk's messages."""
        self._f.seek(pos)
        raw = self._f.read()
        where = f"bag truncated at byte {self._size} inside a record starting at byte {pos}"
        salvaged = 0
        if len(raw) >= 4:
            (hlen,) = _U32.unpack_from(raw, 0)
            try:
                hdr = fields(raw[4 : 4 + hlen]) if 4 + hlen <= len(raw) else {}
            except BagError:
                hdr = {}
            if _op(hdr) == OP_CHUNK and len(raw) > 8 + hlen:
                comp = hdr.get("compression", b"none").decode("ascii", "replace")
                try:
                    data = decompress(comp, raw[8 + hlen :], None, partial=True)
                    before = sum(self._seen.values())
                    yield from self._chunk_records(pos, data)
                    salvaged = sum(self._seen.values()) - before
                except BagError:
                    pass
        self._losses.append(Loss("*", -1, None, None,
                                 f"{where}: {salvaged} messages salvaged, later messages lost"))

    def _residual(self) -> None:
        for cid, n in self._declared.items():
            ch = self._channels.get(cid)
            topic = ch.topic if ch else f"<connection {cid}>"
            counted = sum(l.count for l in self._losses if l.topic == topic and l.count > 0)
            missing = n - self._seen.get(cid, 0) - counted
            if missing > 0:
                self._losses.append(Loss(topic, missing, None, None,
                                         f"the bag's index counts {n} messages, {self._seen.get(cid, 0)} read"))
        for cid, ch in self._channels.items():
            if cid in self._declared:
                self._channels[cid] = ch._replace(declared_count=self._declared[cid])


class Rosbag1Fetcher:
    """Fetches one message of a ROS 1 bag again by (chunk position, offset, length); the
    last decompressed chunk is kept, the file is opened per fetch."""

    def __init__(self, path: Path) -> None:
        self._path = Path(path)
        self._pos = -2
        self._data = b""

    def fetch(self, topic: str, ref: tuple[int, int, int]) -> tuple[str, bytes]:
        pos, start, length = ref
        try:
            with open(self._path, "rb") as f:
                if pos < 0:
                    f.seek(start)
                    return "raw", f.read(length)
                if pos != self._pos:
                    f.seek(pos)
                    (hlen,) = _U32.unpack(f.read(4))
                    hdr = fields(f.read(hlen))
                    (dlen,) = _U32.unpack(f.read(4))
                    raw = f.read(dlen)
                    comp = hdr.get("compression", b"none").decode("ascii", "replace")
                    self._data = decompress(comp, raw, None, partial=len(raw) < dlen)
                    self._pos = pos
        except (OSError, struct.error, BagError) as err:
            raise IngestError(f"{topic}: chunk at byte {pos} unreadable ({err})") from err
        return "raw", bytes(self._data[start : start + length])

    def close(self) -> None:
        self._data = b""
        self._pos = -2
