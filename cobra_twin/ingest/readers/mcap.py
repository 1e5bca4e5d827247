"""MCAP reader that reads every readable record, chunk by chunk, and reports the rest.

Tolerates a missing or broken summary section, a truncated tail (a partly written last
chunk gives up the complete messages it holds), chunks whose CRC fails (dropped; the
message indexes that follow them say which topics lost how many messages), record
headers damaged mid-file (resynchronised on the next chunk), missing schemas or
channels, and encodings it cannot decode.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Generator, Iterator, Mapping
from pathlib import Path
from typing import Any, BinaryIO

import pandas as pd

from cobra_twin.errors import IngestError
from cobra_twin.ingest.decode import normalize_type
from cobra_twin.ingest.readers import mcap_records as rec
from cobra_twin.ingest.readers.base import Channel, Loss, RawBlock, RawMessage
from cobra_twin.ingest.readers.mcap_index import MSG_HEADER, IndexedChunk, indexed_chunk
from cobra_twin.ingest.readers.definitions import channel_decoder
from cobra_twin.ingest.typestores import DecoderUnavailable, store_for_distro

_SCAN_BLOCK = 1 << 20


class _FailedChunk:
    """A dropped chunk waiting for the message indexes that say what it held."""

    def __init__(self, pos: int, start_ns: int | None, end_ns: int | None, reason: str) -> None:
        self.pos, self.start_ns, self.end_ns, self.reason = pos, start_ns, end_ns, reason
        self.per_channel: dict[int, list[int]] = {}


class McapSource:
    """One MCAP file as a :class:`~cobra_twin.ingest.readers.base.LogSource`."""

    format = "mcap"

    def __init__(self, path: Path, topic_types: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        self._hints = dict(topic_types or {})
        try:
            self._f: BinaryIO = open(self.path, "rb")  # noqa: SIM115 - closed in close()
        except OSError as err:
            raise IngestError(f"{self.path}: cannot open ({err.strerror})") from err
        self._size = self.path.stat().st_size
        if self._f.read(8) != rec.MAGIC:
            self._f.close()
            raise IngestError(f"{self.path}: not an MCAP file (bad magic bytes at the start)")
        self._schemas: dict[int, rec.SchemaRec] = {}
        self._chan_recs: dict[int, rec.ChannelRec] = {}
        self._channels: dict[int, Channel] = {}
        self._losses: list[Loss] = []
        self._notes: list[str] = []
        self._meta: dict[str, dict[str, str]] = {}
        self._stats: dict[int, int] | None = None
        self._chunk_offsets: list[int] = []
        self._chunk_len: dict[int, int] = {}  # chunk record offset -> record length (summary)
        self._seen: dict[int, int] = {}
        self._orphans: dict[int, list[int]] = {}
        self._read_summary()

    # -- summary ---------------------------------------------------------------------------

    def _read_summary(self) -> None:
        if self._size < 8 + 29 + 8:
            self._notes.append("no footer: file too short or truncated; read record by record")
            return
        self._f.seek(self._size - 8 - 29)
        tail = self._f.read(29 + 8)
        if tail[-8:] != rec.MAGIC or tail[0] != rec.OP_FOOTER:
            self._notes.append("no valid footer (truncated file?); read record by record")
            return
        c = rec.Cursor(tail, 9)
        summary_start, _offsets, summary_crc = c.u64(), c.u64(), c.u32()
        if summary_start == 0:
            return
        if summary_start >= self._size - 37:
            self._notes.append("footer points outside the file; summary ignored")
            return
        self._f.seek(summary_start)
        data = self._f.read(self._size - 37 - summary_start)
        # the summary CRC covers the summary section and the footer up to the CRC field
        if summary_crc != 0 and zlib.crc32(tail[:25], zlib.crc32(data)) != summary_crc:
            self._notes.append("summary section fails its CRC; ignored, read record by record")
            return
        try:
            self._parse_summary(memoryview(data))
        except rec.ParseError as err:
            self._schemas, self._chan_recs, self._stats = {}, {}, None
            self._chunk_len.clear()
            self._chunk_offsets = []
            self._notes.append(f"summary section unreadable ({err}); read record by record")

    def _parse_summary(self, data: memoryview) -> None:
        pos = 0
        while pos + 9 <= len(data):
            op, length = rec._REC_HDR.unpack_from(data, pos)
            body = data[pos + 9 : pos + 9 + length]
            if len(body) != length:
                raise rec.ParseError("summary record runs past the summary section")
            pos += 9 + length
            if op == rec.OP_SCHEMA:
                s = rec.parse_schema(body)
                self._schemas.setdefault(s.id, s)
            elif op == rec.OP_CHANNEL:
                ch = rec.parse_channel(body)
                self._chan_recs.setdefault(ch.id, ch)
            elif op == rec.OP_CHUNK_INDEX:
                offset, length = rec.parse_chunk_index_span(body)
                self._chunk_offsets.append(offset)
                self._chunk_len[offset] = length
            elif op == rec.OP_STATISTICS:
                self._stats = rec.parse_statistics(body)
        self._chunk_offsets.sort()

    # -- protocol --------------------------------------------------------------------------

    @property
    def channels(self) -> Mapping[int, Channel]:
        for cid in self._chan_recs:
            self._channel(cid)
        return self._channels

    def metadata(self) -> dict[str, str]:
        return dict(self._meta.get("cobra_trial", {}))

    def direct_tables(self) -> dict[str, tuple[str, pd.DataFrame]]:
        return {}

    def losses(self) -> list[Loss]:
        return list(self._losses)

    def notes(self) -> list[str]:
        return list(self._notes)

    def close(self) -> None:
        self._f.close()

    def messages(self) -> Iterator[RawMessage]:
        """Every readable message in file order; damage is recorded in :meth:`losses`."""
        for m in self._walk(blocks=False):
            assert isinstance(m, RawMessage)
            yield m

    def message_blocks(self) -> Iterator[RawMessage | RawBlock]:
        """The messages of :meth:`messages`, but those of a chunk that its message indexes
        describe exactly come as one :class:`RawBlock` per channel (in the order of the
        channels' first messages), not one by one: the same messages, losses and counts."""
        return self._walk(blocks=True)

    def _walk(self, blocks: bool) -> Iterator[RawMessage | RawBlock]:
        pos = 8
        failed: _FailedChunk | None = None
        clean = False
        while pos + 9 <= self._size:
            self._f.seek(pos)
            head = self._f.read(9)
            op, length = rec._REC_HDR.unpack(head)
            known = self._chunk_len.get(pos)
            if known is not None and (op, length) != (rec.OP_CHUNK, known - 9):
                # a damaged chunk record header: the summary's chunk index knows better
                self._notes.append(f"chunk record header at byte {pos} damaged; "
                                   "framed by the summary's chunk index")
                op, length = rec.OP_CHUNK, known - 9
            end = pos + 9 + length
            if op not in rec.KNOWN_OPS:
                self._flush_failed(failed)
                failed = None
                pos = self._resync(pos, f"unreadable record header at byte {pos}")
                continue
            if end > self._size:
                self._flush_failed(failed)
                failed = None
                yield from self._truncated(pos, op, length)
                clean = True  # reported by _truncated
                break
            body = memoryview(self._f.read(length))
            if op != rec.OP_MESSAGE_INDEX:
                self._flush_failed(failed)
                failed = None
            if op in (rec.OP_FOOTER, rec.OP_DATA_END):
                clean = True
                break
            try:
                if op == rec.OP_CHUNK:
                    failed = yield from self._chunk(pos, body, self._index_after(end) if blocks else None)
                elif op == rec.OP_MESSAGE_INDEX:
                    if failed is not None:
                        cid, times = rec.parse_message_index(body)
                        failed.per_channel[cid] = times
                else:
                    yield from self._record(op, body, (-1, pos + 9, length))
            except rec.ParseError as err:
                self._losses.append(Loss("*", -1, None, None, f"record at byte {pos}: {err}"))
            pos = end
        self._flush_failed(failed)
        if not clean:
            self._losses.append(Loss(
                "*", -1, None, None,
                f"file ends at byte {self._size} without a data-end record: truncated, "
                "any later messages lost (count unknown)"))
        self._finish()

    # -- records ---------------------------------------------------------------------------

    def _record(self, op: int, body: memoryview, ref: tuple[int, int, int]) -> Iterator[RawMessage]:
        if op == rec.OP_MESSAGE:
            cid, log_t = rec.parse_message_header(body)
            yield from self._message(cid, log_t, body[22:], (ref[0], ref[1], ref[2]))
        elif op == rec.OP_SCHEMA:
            s = rec.parse_schema(body)
            self._schemas.setdefault(s.id, s)
        elif op == rec.OP_CHANNEL:
            ch = rec.parse_channel(body)
            self._chan_recs.setdefault(ch.id, ch)
        elif op == rec.OP_METADATA:
            name, values = rec.parse_metadata(body)
            self._meta[name] = values

    def _message(
        self, cid: int, log_t: int, data: memoryview, ref: tuple[int, int, int]
    ) -> Iterator[RawMessage]:
        if cid not in self._chan_recs:
            self._orphans.setdefault(cid, []).append(log_t)
            return
        self._channel(cid)
        self._seen[cid] = self._seen.get(cid, 0) + 1
        yield RawMessage(cid, log_t, data, ref)

    def _chunk(self, pos: int, body: memoryview,
               index: dict[int, Any] | None = None) -> Generator[RawMessage | RawBlock, None, _FailedChunk | None]:
        try:
            chunk = rec.parse_chunk(body)
        except rec.ParseError as err:
            return _FailedChunk(pos, None, None, f"chunk at byte {pos} unreadable ({err})")
        try:
            data = rec.decompress_chunk(chunk)
        except rec.ParseError as err:
            return _FailedChunk(pos, chunk.start_ns, chunk.end_ns, f"chunk at byte {pos}: {err}")
        laid = None if index is None else indexed_chunk(data, index)
        if laid is None:
            yield from self._chunk_records(pos, data)
        else:
            yield from self._chunk_blocks(pos, data, laid)
        return None

    def _index_after(self, end: int) -> dict[int, Any] | None:
        """The message indexes that follow the chunk ending at ``end`` (channel -> record
        offsets); None when there are none or one is unreadable."""
        out: dict[int, Any] = {}
        pos = end
        while pos + 9 <= self._size:
            self._f.seek(pos)
            op, length = rec._REC_HDR.unpack(self._f.read(9))
            if op != rec.OP_MESSAGE_INDEX or pos + 9 + length > self._size:
                break
            try:
                cid, offsets = rec.parse_message_index_offsets(memoryview(self._f.read(length)))
            except rec.ParseError:
                return None
            out[cid] = offsets
            pos += 9 + length
        return out or None

    def _chunk_blocks(self, pos: int, data: bytes | memoryview,
                      laid: IndexedChunk) -> Iterator[RawMessage | RawBlock]:
        view = memoryview(data)
        for op, start, length in laid.others:  # schemas and channels first: the messages need them
            try:  # none of these is a message (indexed_chunk checked): nothing is yielded
                yield from self._record(op, view[start : start + length], (pos, start, length))
            except rec.ParseError as err:
                self._losses.append(Loss("*", 1, None, None, f"record inside chunk at byte {pos}: {err}"))
        for run in laid.runs:
            cid = run.channel_id
            if cid not in self._chan_recs:
                self._orphans.setdefault(cid, []).extend(run.log_t_ns.tolist())
                continue
            self._channel(cid)
            self._seen[cid] = self._seen.get(cid, 0) + len(run.log_t_ns)
            yield RawBlock(cid, run.log_t_ns, run.starts, run.lengths, view, pos, MSG_HEADER)

    def _chunk_records(self, pos: int, data: bytes | memoryview) -> Iterator[RawMessage]:
        # hot loop: messages are unpacked inline rather than through _record/_message
        view = memoryview(data)
        chans, seen, orphans = self._chan_recs, self._seen, self._orphans
        unpack = rec._MSG_HDR.unpack_from
        for op, start, length in rec.iter_chunk_records(view):
            if op == rec.OP_MESSAGE and length >= 22:
                cid, _seq, log_t, _pub = unpack(view, start)
                if cid not in chans:
                    orphans.setdefault(cid, []).append(log_t)
                    continue
                if cid not in self._channels:
                    self._channel(cid)
                seen[cid] = seen.get(cid, 0) + 1
                yield RawMessage(cid, log_t, view[start + 22 : start + length], (pos, start, length))
                continue
            try:
                yield from self._record(op, view[start : start + length], (pos, start, length))
            except rec.ParseError as err:
                self._losses.append(
                    Loss("*", 1, None, None, f"record inside chunk at byte {pos}: {err}")
                )

    def _truncated(self, pos: int, op: int, length: int) -> Iterator[RawMessage]:
        """The file ends inside the record at ``pos``: salvage complete messages."""
        self._f.seek(pos + 9)
        body = memoryview(self._f.read())
        where = f"file truncated at byte {self._size} inside a record starting at byte {pos}"
        if op != rec.OP_CHUNK:
            self._losses.append(Loss("*", -1, None, None, where))
            return
        salvaged = 0
        start_ns = end_ns = None
        try:
            c = rec.Cursor(body)
            start_ns, end_ns, _usize, _crc = c.u64(), c.u64(), c.u64(), c.u32()
            comp = c.string()
            c.u64()
            partial = rec.partial_decompress(comp, bytes(body[c.pos :]))
            before = sum(self._seen.values())
            yield from self._chunk_records(pos, partial)
            salvaged = sum(self._seen.values()) - before
        except rec.ParseError:
            pass
        self._losses.append(
            Loss("*", -1, start_ns, end_ns, f"{where}: {salvaged} messages salvaged, the rest lost")
        )

    def _flush_failed(self, failed: _FailedChunk | None) -> None:
        if failed is None:
            return
        if not failed.per_channel:
            self._losses.append(Loss("*", -1, failed.start_ns, failed.end_ns, failed.reason))
            return
        for cid, times in failed.per_channel.items():
            topic = self._chan_recs[cid].topic if cid in self._chan_recs else f"<channel {cid}>"
            t0 = min(times) if times else failed.start_ns
            t1 = max(times) if times else failed.end_ns
            self._losses.append(Loss(topic, len(times), t0, t1, failed.reason))

    def _resync(self, pos: int, reason: str) -> int:
        nxt = next((o for o in self._chunk_offsets if o > pos), None)
        if nxt is None:
            nxt = self._scan_for_chunk(pos + 1)
        t_end = self._size if nxt is None else nxt
        self._losses.append(
            Loss("*", -1, None, None, f"{reason}: bytes {pos}..{t_end} skipped")
        )
        return self._size if nxt is None else nxt

    def _scan_for_chunk(self, start: int) -> int | None:
        """Offset of the next byte sequence that parses as a whole chunk record."""
        pos = start
        while pos < self._size:
            self._f.seek(pos)
            block = self._f.read(_SCAN_BLOCK + 64)
            i = block.find(b"\x06")
            while i != -1 and i < _SCAN_BLOCK:
                if self._looks_like_chunk(pos + i):
                    return pos + i
                i = block.find(b"\x06", i + 1)
            pos += _SCAN_BLOCK
        return None

    def _looks_like_chunk(self, pos: int) -> bool:
        self._f.seek(pos)
        head = self._f.read(9 + 36 + 4 + 4)  # record header + chunk header with a 4-byte codec name
        if len(head) < 9 + 36:
            return False
        c = rec.Cursor(head)
        c.pos = 1
        try:
            length = c.u64()
            c.u64(), c.u64(), c.u64(), c.u32()
            n = c.u32()
            if n not in (0, 3, 4) or pos + 9 + length > self._size:
                return False
            comp = bytes(c.raw(n)).decode("ascii")
            if comp not in ("", "lz4", "zstd"):
                return False
            return c.u64() == length - (8 * 3 + 4 + 4 + n + 8)
        except (rec.ParseError, UnicodeDecodeError):
            return False

    def _finish(self) -> None:
        for cid, times in self._orphans.items():
            self._losses.append(
                Loss(f"<channel {cid}>", len(times), min(times), max(times),
                     f"no Channel record for channel id {cid}")
            )
        if self._stats is None:
            return
        for cid, expected in self._stats.items():
            topic = self._chan_recs[cid].topic if cid in self._chan_recs else f"<channel {cid}>"
            accounted = self._seen.get(cid, 0) + sum(
                max(loss.count, 0) for loss in self._losses if loss.topic == topic
            )
            if expected > accounted:
                self._losses.append(
                    Loss(topic, expected - accounted, None, None,
                         "counted by the summary statistics but not found in the data section")
                )

    # -- channels --------------------------------------------------------------------------

    def _channel(self, cid: int) -> Channel:
        ch = self._channels.get(cid)
        if ch is not None:
            return ch
        c = self._chan_recs[cid]
        schema = self._schemas.get(c.schema_id)
        # ROS 1 channels name types 'pkg/Type'; the type stores know 'pkg/msg/Type'
        msgtype = normalize_type(schema.name) if schema is not None else self._hints.get(c.topic, "")
        decode, error = None, None
        if schema is None and c.schema_id != 0 and not msgtype:
            error = f"schema id {c.schema_id} is missing from the file and the topic has no known type"
        else:
            try:
                decode, notes = channel_decoder(
                    msgtype,
                    c.message_encoding,
                    schema.encoding if schema is not None else "",
                    schema.data.decode("utf-8", "replace") if schema is not None else "",
                    store_for_distro(None, c.message_encoding == "ros1"),
                    defined=schema is not None,
                )
                if schema is None:
                    notes.append(f"schema id {c.schema_id} missing: assumed {msgtype} from the topic name")
                self._notes.extend(f"{c.topic}: {n}" for n in notes)
            except DecoderUnavailable as err:
                error = str(err)
        declared = self._stats.get(cid) if self._stats else None
        ch = Channel(cid, c.topic, msgtype, c.message_encoding, decode, error, declared)
        self._channels[cid] = ch
        return ch


class McapFetcher:
    """Fetches single messages of an MCAP file by reference; the last decompressed chunk is
    kept, the file is opened per fetch (no handle outlives a call)."""

    def __init__(self, path: Path) -> None:
        self._path = Path(path)
        self._chunk_pos = -2
        self._chunk_data: bytes | memoryview = b""

    def fetch(self, topic: str, ref: tuple[int, int, int]) -> tuple[str, bytes]:
        pos, start, length = ref
        try:
            with open(self._path, "rb") as f:
                if pos < 0:
                    f.seek(start)
                    return "raw", f.read(length)[22:]
                if pos != self._chunk_pos:
                    f.seek(pos)
                    _op, rlen = rec._REC_HDR.unpack(f.read(9))
                    chunk = rec.parse_chunk(memoryview(f.read(rlen)))
                    try:
                        self._chunk_data = rec.decompress_chunk(chunk, check_crc=False)
                    except rec.ParseError:  # a cut last chunk: what ingest salvaged of it
                        self._chunk_data = rec.partial_decompress(chunk.compression, bytes(chunk.records))
                    self._chunk_pos = pos
        except (OSError, struct.error, rec.ParseError) as err:
            raise IngestError(f"{topic}: message at byte {pos} no longer readable ({err})") from err
        return "raw", bytes(self._chunk_data[start + 22 : start + length])

    def close(self) -> None:
        self._chunk_data = b""
        self._chunk_pos = -2
