"""ROS 1 bags (format 2.0; plain, bz2 or lz4 chunks), read record by record.

rosbags' reader needs the index section at the end of the bag, which a recorder killed
mid-trial never writes (``.bag.active``), and stops at the first bad chunk; this walker
reads every chunk in file order instead, checks bz2's block CRCs, salvages the complete
messages of a cut last chunk and reports, per topic, what the index records after a
dropped chunk say it held. A record header damaged mid-file is resynchronised on: the
next chunk the index section lists, or else the next offset that parses as a top-level
record. Decoders are built per connection from the definition stored
in the bag; types it refers to without defining (the legacy ``roslib/Header`` of old
bags, which makes rosbags' AnyReader fail) come from the Noetic default store. The record
format itself (framing, fields, decompression, plausibility, scanning) is in
:mod:`cobra_twin.ingest.readers.rosbag1_records`.
"""

from __future__ import annotations

import struct
from bisect import bisect_right
from collections.abc import Generator, Iterator, Mapping
from pathlib import Path
from typing import BinaryIO, NamedTuple

import pandas as pd

from cobra_twin.errors import IngestError
from cobra_twin.ingest.decode import normalize_type
from cobra_twin.ingest.readers.base import Channel, Loss, RawMessage
from cobra_twin.ingest.readers.definitions import channel_decoder
from cobra_twin.ingest.readers.rosbag1_records import (
    MAGIC,
    OP_BAG_HEADER,
    OP_CHUNK,
    OP_CHUNK_INFO,
    OP_CONNECTION,
    OP_INDEX,
    OP_MSG,
    RESYNC_OPS,
    U32,
    BagError,
    BagFile,
    RecordHead,
    decompress,
    fields,
    index_times,
    opcode,
    plausible,
    records,
    time_ns,
    u32,
    u64,
)
from cobra_twin.ingest.typestores import DecoderUnavailable

_LEGACY = {"roslib/Header": "std_msgs/Header"}


class _Failed(NamedTuple):
    """A chunk (or record) that could not be read, waiting for the index records after it."""

    pos: int
    reason: str


class _ChunkInfo(NamedTuple):
    """What the index section says one chunk holds: its time span (ns), messages per connection."""

    start_ns: int
    end_ns: int
    counts: dict[int, int]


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
        self._bag = BagFile(self._f, self._size)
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
        head = self._bag.header(len(MAGIC))
        if head is None or opcode(head.hdr) != OP_BAG_HEADER:
            return
        self._bag_header(head.hdr)
        pos: int | None = self._index_pos
        if not len(MAGIC) < self._index_pos < self._size:
            return
        while pos is not None and pos + 8 <= self._size:
            pos = self._index_section_record(pos)
        listed = head.hdr.get("chunk_count", b"")
        if len(listed) == 4 and len(self._chunk_infos) == u32(listed):  # else it misses chunks
            self._chunk_starts = sorted(p for p in self._chunk_infos if len(MAGIC) < p < self._index_pos)

    def _index_section_record(self, pos: int) -> int | None:
        """Reads the index section's record at ``pos`` (a connection or a chunk info); where
        the next record starts, None when nothing readable follows."""
        rec = self._bag.header(pos)
        if rec is None:
            found = self._bag.scan(pos + 1, RESYNC_OPS | {OP_CONNECTION})
            self._notes.append(f"index section: record at byte {pos} unreadable; "
                               + (f"resumed at byte {found}" if found else "the rest ignored"))
            return found
        hdr, ds, dl = rec
        if opcode(hdr) == OP_CONNECTION:
            self._connection(hdr, self._bag.data(ds, dl))
        elif opcode(hdr) == OP_CHUNK_INFO and plausible(hdr, dl):
            self._chunk_infos[u64(hdr["chunk_pos"])] = _ChunkInfo(
                time_ns(hdr["start_time"]), time_ns(hdr["end_time"]),
                {int(c): int(k) for c, k in struct.iter_unpack("<II", self._bag.data(ds, dl))})
        return ds + dl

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
            head = self._bag.header(pos)
            limit = self._limit(pos)
            if head is None or not plausible(head.hdr, head.dlen) or head.dstart + head.dlen > limit:
                self._flush(pending, per_conn)
                jump = self._resync(pos, head, limit, pending is not None, last_good)
                pending, per_conn = None, {}
                if jump is None:
                    yield from self._cut(pos)
                    return
                pos, pending = jump
                continue
            hdr, dstart, dlen = head
            op = opcode(hdr)
            if op != OP_INDEX:
                self._flush(pending, per_conn)
                pending, per_conn = None, {}
            if op == OP_CHUNK:
                pending = yield from self._chunk(pos, hdr, dstart, dlen)
                last_good = pos if pending is None else last_good
            elif op == OP_INDEX and pending is not None:
                self._index(hdr, dstart, dlen, per_conn)
            else:
                yield from self._plain_record(head)
            pos = dstart + dlen
        self._finish(pos, pending, per_conn)

    # -- records ---------------------------------------------------------------------------

    def _plain_record(self, head: RecordHead) -> Iterator[RawMessage]:
        """A top-level record other than a chunk or an index record."""
        hdr, dstart, dlen = head
        op = opcode(hdr)
        if op == OP_BAG_HEADER:
            self._bag_header(hdr)
        elif op == OP_CONNECTION:
            self._connection(hdr, self._bag.data(dstart, dlen))
        elif op == OP_CHUNK_INFO:
            self._chunk_info(self._bag.data(dstart, dlen))
        elif op == OP_MSG:  # a message outside chunks (not written by rosbag, but legal)
            yield from self._message(hdr, memoryview(self._bag.data(dstart, dlen)), (-1, dstart, dlen))

    def _finish(self, pos: int, pending: _Failed | None, per_conn: dict[int, list[int]]) -> None:
        """The walk reached the end of the file at ``pos``: the losses it still owes."""
        self._flush(pending, per_conn)
        if self._index_pos == 0 or pos < self._index_pos:
            self._losses.append(Loss("*", -1, None, None, "bag has no index section (recording "
                                     "not closed?): read by chunks; later messages, if any, lost"))
        self._residual()

    def _limit(self, pos: int) -> int:
        """Where a record at ``pos`` must end: at the next chunk the index lists (or the
        index section), or at the end of the file when there is no index to say."""
        if not self._chunk_starts or pos >= self._index_pos:
            return self._size
        k = bisect_right(self._chunk_starts, pos)
        return self._chunk_starts[k] if k < len(self._chunk_starts) else self._index_pos

    def _resync(self, pos: int, head: RecordHead | None, limit: int,
                after_failed: bool, last_good: int) -> tuple[int, _Failed | None] | None:
        """Where to read on after the unusable record at ``pos``, and the lost chunk that
        the index records found there count, if any; None when nothing readable follows
        (the bag is cut inside this record)."""
        what = ("header unreadable" if head is None else f"header of op {opcode(head.hdr)} malformed"
                if not plausible(head.hdr, head.dlen) else "record runs past the next chunk the index lists")
        if self._chunk_starts and pos < self._index_pos:
            return self._skip_to_listed(pos, what, limit)
        if head is not None:  # only the fields are bad: the lengths still frame the record
            nxt, how = head.dstart + head.dlen, "its lengths"
        else:
            ops = RESYNC_OPS | {OP_CONNECTION} if 0 < self._index_pos <= pos else RESYNC_OPS
            found = self._bag.scan(pos + 1, ops)
            if found is None:
                return None
            nxt, how = found, "scanning"
        reason = f"record at byte {pos}: {what}; bytes {pos}..{nxt} skipped (next record found by {how})"
        after = self._bag.header(nxt)
        if after is not None and opcode(after.hdr) == OP_INDEX and plausible(after.hdr, after.dlen) and (
                after_failed or not self._bag.indexes_chunk(last_good, after)):
            return nxt, _Failed(pos, f"{reason}; the index records there count a lost chunk")
        self._losses.append(Loss("*", -1, None, None, reason))
        return nxt, None

    def _skip_to_listed(self, pos: int, what: str, limit: int) -> tuple[int, _Failed | None]:
        """Resync on the next chunk the index section lists (at ``limit``); the record at
        ``pos`` is a failed chunk when the index lists one there."""
        is_chunk = pos in self._chunk_infos
        reason = (f"{'chunk' if is_chunk else 'record'} at byte {pos}: {what}; bytes {pos}..{limit} "
                  f"skipped to the {'next chunk' if limit < self._index_pos else 'index section'}"
                  f" the bag's index lists")
        if is_chunk:
            return limit, _Failed(pos, reason)
        self._losses.append(Loss("*", -1, None, None, f"{reason} (no chunk among them)"))
        return limit, None

    def _bag_header(self, hdr: dict[str, bytes]) -> None:
        try:
            self._index_pos = struct.unpack("<Q", hdr.get("index_pos", b"\0" * 8))[0]
        except struct.error:
            self._index_pos = 0

    def _chunk(self, pos: int, hdr: dict[str, bytes], dstart: int, dlen: int
               ) -> Generator[RawMessage, None, _Failed | None]:
        comp = hdr.get("compression", b"none").decode("ascii", "replace")
        try:
            size = u32(hdr["size"]) if "size" in hdr else None
            data = decompress(comp, self._bag.data(dstart, dlen), size)
        except BagError as err:
            return _Failed(pos, f"chunk at byte {pos}: {err}")
        yield from self._chunk_records(pos, data)
        return None

    def _chunk_records(self, pos: int, data: bytes) -> Iterator[RawMessage]:
        view = memoryview(data)
        try:
            for _rpos, hdr, ds, dl in records(view):
                op = opcode(hdr)
                if op == OP_MSG:
                    yield from self._message(hdr, view[ds : ds + dl], (pos, ds, dl))
                elif op == OP_CONNECTION:
                    self._connection(hdr, bytes(view[ds : ds + dl]))
        except BagError as err:
            self._losses.append(Loss("*", -1, None, None, f"chunk at byte {pos}: record unreadable ({err})"))

    def _message(self, hdr: dict[str, bytes], data: memoryview, ref: tuple[int, int, int]
                 ) -> Iterator[RawMessage]:
        try:
            cid, t = u32(hdr["conn"]), time_ns(hdr["time"])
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
            cid = u32(hdr["conn"])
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
            decode, notes = channel_decoder(msgtype, "ros1", "ros1msg", text, "ros1_noetic",
                                            defined="message_definition" in info)
            if legacy:
                notes.append("legacy roslib/Header definition read as std_msgs/Header")
            self._notes.extend(f"{topic}: {n}" for n in notes)
            self._channels[cid] = Channel(cid, topic, msgtype, "ros1", decode, None)
        except DecoderUnavailable as err:
            self._channels[cid] = Channel(cid, topic, msgtype, "ros1", None, str(err))

    def _index(self, hdr: dict[str, bytes], dstart: int, dlen: int, per_conn: dict[int, list[int]]) -> None:
        try:
            cid = u32(hdr["conn"])
            per_conn[cid] = index_times(self._bag.data(dstart, dlen))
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
            (hlen,) = U32.unpack_from(raw, 0)
            try:
                hdr = fields(raw[4 : 4 + hlen]) if 4 + hlen <= len(raw) else {}
            except BagError:
                hdr = {}
            if opcode(hdr) == OP_CHUNK and len(raw) > 8 + hlen:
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
                    (hlen,) = U32.unpack(f.read(4))
                    hdr = fields(f.read(hlen))
                    (dlen,) = U32.unpack(f.read(4))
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
