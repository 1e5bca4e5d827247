"""One pass over a log source: messages -> per-topic tables, image references, losses.

The result (:class:`Ingested`) does not depend on the topic map's role choices, so it
is what the Parquet cache stores; :mod:`cobra_twin.ingest.opener` turns it into a Trial.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from cobra_twin.ingest import batch
from cobra_twin.ingest.aside import AsideSpool, AsideTable
from cobra_twin.ingest.calibration import Calibration
from cobra_twin.ingest.column_store import ColumnStore
from cobra_twin.ingest.decode import IMAGE_TYPES, normalize_type, row_function, stamp_ns
from cobra_twin.ingest.images import header_stamp_ns
from cobra_twin.ingest.readers import Channel, LogSource, Loss, RawBlock, RawMessage
from cobra_twin.ingest.typestores import RosbagsDecoder
from cobra_twin.ingest.validate import StreamStats, non_finite_rows, stream_stats

_FRONT = ("t_ns", "log_t_ns")


@dataclass(frozen=True)
class ImageStream:
    """References of one image topic: refs has t_ns, log_t_ns, ref0, ref1, ref2."""

    msgtype: str
    encoding: str
    refs: pd.DataFrame


@dataclass(frozen=True)
class Ingested:
    """Everything read from one log, before roles are chosen."""

    source: str
    format: str
    metadata: dict[str, str]
    topic_types: dict[str, str]
    tables: dict[str, pd.DataFrame]
    images: dict[str, ImageStream]
    stats: dict[str, StreamStats]
    losses: list[Loss]
    notes: list[str]
    calibration: Calibration | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    #: tables written to temporary files as they were decoded (``ingest_source``'s ``aside``),
    #: by topic: never in memory whole, and not in ``tables``
    aside: dict[str, AsideTable] = field(default_factory=dict)


class _Acc:
    """Per-topic accumulator.

    Topics of a type :mod:`cobra_twin.ingest.batch` decodes column-wise keep their CDR bytes
    in ``pending`` (one block of up to ``BLOCK`` messages of the first message's layout) and
    decode them a block at a time into ``store`` (one array per column, see
    :mod:`cobra_twin.ingest.column_store`); ``parts`` holds, in message order, what comes after
    a block the store cannot take (tables of messages decoded one by one, or column blocks).
    """

    __slots__ = ("msgtype", "rows", "t", "log_t", "refs", "fail", "fail_t", "error", "fn",
                 "image", "cdr", "encoding", "layout", "first", "pending", "pending_log_t", "parts",
                 "counted", "non_finite", "spoiled", "store", "expected", "spool")

    def __init__(self, ch: Channel, count_only: bool = False, spool: bool = False) -> None:
        self.msgtype = normalize_type(ch.msgtype)
        self.encoding = ch.encoding
        self.rows: list[dict[str, Any]] = []
        self.t = array("q")  # int64 stamps: 8 bytes each, not a Python int's 32
        self.log_t = array("q")
        self.refs: list[tuple[int, int, int]] = []
        self.fail = 0
        self.fail_t: list[int] = []
        self.error: str | None = ch.decode_error
        self.fn = row_function(self.msgtype)
        self.image = self.msgtype in IMAGE_TYPES and ch.encoding in ("cdr", "ros1")
        self.cdr = ch.encoding == "cdr"
        # None: not tried yet; False: this topic is decoded message by message
        self.layout: batch.Layout | None | bool = None if (
            self.cdr and self.fn is not None and batch.batchable(self.msgtype)
            and isinstance(ch.decode, RosbagsDecoder)) else False
        self.first = b""
        self.pending = bytearray()
        self.pending_log_t: list[int] = []
        # the column blocks in one array per column while they agree (then ``parts``: tables, or
        # column blocks, after it in message order)
        self.store: ColumnStore | None = None
        self.expected = ch.declared_count
        self.parts: list[pd.DataFrame | dict[str, Any]] = []
        # a topic the caller lets go (``skip``): its column blocks are reduced to their stamps and
        # their count of non-finite rows (``non_finite``) as they are decoded, and dropped;
        # ``counted`` is the blocks' columns and dtypes while they all agree, else ``spoiled``
        self.counted: tuple[tuple[str, str], ...] | None = () if count_only or spool else None
        self.non_finite = 0
        self.spoiled = False
        # a topic set aside (``aside``): reduced as a skipped one is, its blocks' columns also
        # written to a temporary file as they are decoded (the table is made from it at the end)
        self.spool = AsideSpool() if spool else None


BLOCK = 4096  # messages decoded column-wise at a time (bounds the raw bytes held)


#: messages between two calls of ``ingest_source``'s progress callback
PROGRESS_EVERY = 2000


class SkipNotExact(Exception):
    """A skipped topic's blocks did not all share one set of columns and dtypes, or some of its
    messages were decoded one by one after reduced blocks: its statistics could not be the full
    read's, so the caller reads the log again without skipping (internal to ingest)."""


def declared_total(src: LogSource) -> int | None:
    """The number of messages the log's own index declares, or None where a channel has none."""
    counts = [ch.declared_count for ch in src.channels.values()]
    if not counts or any(c is None for c in counts):
        return None
    return sum(c for c in counts if c is not None)


def ingest_source(src: LogSource, progress: Callable[[int], object] | None = None,
                  skip: frozenset[str] = frozenset(), aside: frozenset[str] = frozenset()) -> Ingested:
    """Read every message of ``src`` once.

    ``progress``, when given, is called with the number of messages read since its last
    call, every :data:`PROGRESS_EVERY` messages and once at the end. ``skip``: topics whose
    table the caller will not read: their messages are decoded a block at a time for the
    validation report (stamps, non-finite rows: the same statistics as a full read) and their
    columns dropped there, so the result has no table for them. ``aside``: topics whose table
    the caller sets aside until a late reader (:class:`~cobra_twin.ingest.aside.AsideTable`):
    reduced as skipped ones are, and their blocks' columns written to a temporary file as they
    are decoded, so the table (in ``Ingested.aside``, not ``tables``) is never whole in memory.

    Raises
    ------
    SkipNotExact
        A skipped or set-aside topic could not be reduced exactly (see :class:`SkipNotExact`):
        read again without ``skip`` and ``aside``.
    """
    accs: dict[str, _Acc] = {}
    by_id: dict[int, tuple[Channel, _Acc]] = {}

    def lookup(cid: int) -> tuple[Channel, _Acc] | None:
        ch = src.channels.get(cid)
        if ch is None:
            return None
        acc = accs.get(ch.topic)
        if acc is None:
            acc = accs[ch.topic] = _Acc(ch, ch.topic in skip, ch.topic in aside and ch.topic not in skip)
        by_id[cid] = (ch, acc)
        return by_id[cid]

    n_read = 0
    blocks = getattr(src, "message_blocks", None)
    for m in src.messages() if blocks is None else blocks():
        n = 1 if isinstance(m, RawMessage) else len(m.log_t_ns)
        n_read += n
        if progress is not None and n_read >= PROGRESS_EVERY:
            progress(n_read)
            n_read = 0
        entry = by_id.get(m.channel_id) or lookup(m.channel_id)
        if entry is None:
            continue
        ch, acc = entry
        if isinstance(m, RawMessage):
            _take_message(ch, acc, m)
        elif n:
            _take_block(ch, acc, m)
    if progress is not None:
        progress(n_read)
    for ch in src.channels.values():  # topics without messages
        if ch.topic not in accs:
            accs[ch.topic] = _Acc(ch)
        else:
            _flush(ch, accs[ch.topic])
    return _finish(src, accs)


def _take_message(ch: Channel, acc: _Acc, m: RawMessage) -> None:
    if acc.layout is False or not _take_batched(ch, acc, m.log_t_ns, m.data):
        _take(ch, acc, m.log_t_ns, m.data, m.ref)


def _take_block(ch: Channel, acc: _Acc, b: RawBlock) -> None:
    """A channel's messages of one chunk: queued for column-wise decoding at once when they all
    have the topic's layout size, else one by one (the same rows either way)."""
    k0 = 0
    if acc.layout is None:  # the topic's first message sets its layout
        _take_message(ch, acc, b.message(0))
        k0 = 1
    layout = acc.layout
    sizes = b.lengths[k0:]
    if isinstance(layout, batch.Layout) and bool(np.all(sizes == layout.size)):
        if len(sizes):
            acc.pending += _rows(b.buf, b.starts[k0:], layout.size).tobytes()
            acc.pending_log_t.extend(b.log_t_ns[k0:].tolist())
            if len(acc.pending_log_t) >= BLOCK:
                _flush(ch, acc)
        return
    for k in range(k0, len(b.log_t_ns)):
        _take_message(ch, acc, b.message(k))


def _rows(buf: memoryview, starts: Any, size: int) -> Any:
    """The ``size`` bytes at each of ``starts`` in ``buf``, as a (n, size) uint8 array: rows of a
    read-only sliding window over the buffer, so each row is one contiguous copy."""
    arr = np.frombuffer(buf, np.uint8)
    win = np.lib.stride_tricks.as_strided(arr, (len(arr) - size + 1, size), (1, 1), writeable=False)
    return win[starts]


def _take_batched(ch: Channel, acc: _Acc, log_t: int, data: Any) -> bool:
    """Queue one message for column-wise decoding; False: decode it one by one instead."""
    if acc.layout is None:  # the first message: its layout, checked against the row function
        acc.layout = _checked_layout(ch, acc, bytes(data))
        if acc.layout is False:
            return False
        acc.first = bytes(data)
    layout = acc.layout
    assert isinstance(layout, batch.Layout)
    if len(data) != layout.size:
        _flush(ch, acc)
        return False
    acc.pending += data
    acc.pending_log_t.append(log_t)
    if len(acc.pending_log_t) >= BLOCK:
        _flush(ch, acc)
    return True


def _checked_layout(ch: Channel, acc: _Acc, raw: bytes) -> batch.Layout | bool:
    """The layout of a topic's first message, if column-wise decoding of it gives exactly the
    row function's row (else False: the topic is decoded message by message)."""
    dec = ch.decode
    assert isinstance(dec, RosbagsDecoder) and acc.fn is not None
    layout = batch.layout_of(dec.store, dec.typename, raw)
    if layout is None:
        return False
    try:
        rows = acc.fn(dec(raw))
    except Exception:  # a first message rosbags cannot decode: the per-message path reports it
        return False
    cols = batch.decode_block(acc.msgtype, layout, raw, raw, 1)
    if cols is None or len(rows) != 1 or list(rows[0]) != list(cols):
        return False
    for k, v in rows[0].items():
        c = cols[k][0]
        if type(v) is not type(c.item() if hasattr(c, "item") else c) or not (v == c or (v != v and c != c)):
            return False
    return layout


def _flush(ch: Channel, acc: _Acc) -> None:
    """Decode the queued block: column-wise, or one by one where a message breaks the layout."""
    n = len(acc.pending_log_t)
    if not n:
        return
    assert isinstance(acc.layout, batch.Layout)
    cols = batch.decode_block(acc.msgtype, acc.layout, acc.first, acc.pending, n)
    log_t = acc.pending_log_t
    if cols is None:
        size = acc.layout.size
        raw = bytes(acc.pending)
        for k, lt in enumerate(log_t):
            _take(ch, acc, lt, raw[k * size : (k + 1) * size], (-1, -1, -1))
    else:
        if acc.rows:  # keep message order: rows decoded one by one before this block
            acc.parts.append(_frame(acc.rows))
            acc.rows = []
        cols["log_t_ns"] = np.asarray(log_t, dtype=np.int64)
        if _counted(acc, cols):
            if acc.spool is not None and not acc.spool.append(cols):
                acc.spoiled = True  # columns the file cannot take: the topic is read again whole
            _stored(acc, {"t_ns": cols["t_ns"], "log_t_ns": cols["log_t_ns"]})
        elif not _stored(acc, cols):
            acc.parts.append(cols)
            acc.t.frombytes(np.ascontiguousarray(cols["t_ns"], dtype=np.int64).tobytes())
            acc.log_t.extend(log_t)
    acc.pending = bytearray()
    acc.pending_log_t = []


def _counted(acc: _Acc, cols: dict[str, Any]) -> bool:
    """For a skipped topic, a decoded block reduced to its count of non-finite rows (True: the
    caller keeps only its stamps). Exact while every block of the topic has the same columns and
    dtypes and none was decoded message by message: the table they would make is then their
    concatenation, whose non-finite rows are the blocks'."""
    if acc.counted is None:
        return False
    kinds = tuple((k, np.asarray(v).dtype.str) for k, v in cols.items())
    if acc.parts or acc.rows or (acc.counted and kinds != acc.counted):
        acc.spoiled = acc.spoiled or bool(acc.counted)
        return False
    acc.counted = kinds
    acc.non_finite += non_finite_rows(cols, acc.msgtype)
    return True


def _stored(acc: _Acc, cols: dict[str, Any]) -> bool:
    """A decoded block into the topic's column store (True), while nothing came before it that
    is not in the store and it has the store's columns. The store holds the topic's first
    messages (its stamps are not in ``acc.t``, which has those of the messages after it); a
    skipped topic's holds only the stamps of its reduced blocks."""
    if acc.parts or acc.rows:
        acc.spoiled = acc.spoiled or bool(acc.counted)
        return False
    if acc.store is None:
        acc.store = ColumnStore(cols, acc.expected)
        return True
    kept = acc.store.append(cols)
    acc.spoiled = acc.spoiled or (bool(acc.counted) and not kept)
    return kept


def _stamps(acc: _Acc) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """The topic's header stamps and log times (ns) in message order: its store's, then the rest."""
    t, log_t = np.asarray(acc.t, np.int64), np.asarray(acc.log_t, np.int64)
    if acc.store is None:
        return t, log_t
    head = acc.store.columns()
    if not len(t):
        return head["t_ns"], head["log_t_ns"]
    return np.concatenate([head["t_ns"], t]), np.concatenate([head["log_t_ns"], log_t])


def _take(ch: Channel, acc: _Acc, log_t: int, data: Any, ref: tuple[int, int, int]) -> None:
    if acc.image:
        try:
            t = header_stamp_ns(data, acc.cdr)
        except Exception as err:  # short or garbled message
            _fail(acc, log_t, f"image header unreadable ({type(err).__name__})")
            return
        acc.t.append(t)
        acc.log_t.append(log_t)
        acc.refs.append(ref)
        return
    if ch.decode is None:
        _fail(acc, log_t, ch.decode_error or "no decoder")
        return
    if acc.fn is None:  # type without a table form: decoded to check it, then counted
        try:
            ch.decode(data)
        except Exception as err:  # rosbags/json raise many types on bad bytes
            _fail(acc, log_t, f"decode failed ({type(err).__name__}: {str(err)[:80]})")
            return
        acc.t.append(log_t)
        acc.log_t.append(log_t)
        return
    try:
        rows = acc.fn(ch.decode(data))
    except Exception as err:  # rosbags/json raise many types on bad bytes
        _fail(acc, log_t, f"decode failed ({type(err).__name__}: {str(err)[:80]})")
        return
    for r in rows:
        r["log_t_ns"] = log_t
    acc.rows.extend(rows)
    acc.t.append(rows[0]["t_ns"] if rows else log_t)
    acc.log_t.append(log_t)


def _fail(acc: _Acc, log_t: int, why: str) -> None:
    acc.fail += 1
    acc.fail_t.append(log_t)
    if acc.error is None:
        acc.error = why


def _frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    df = pd.DataFrame.from_records(rows)
    cols = [c for c in _FRONT if c in df] + [c for c in df.columns if c not in _FRONT]
    df = df[cols]
    for c in _FRONT:
        df[c] = df[c].astype(np.int64)
    return df


def _front_first(names: list[str]) -> list[str]:
    """Column order of a table: the stamps first, then the rest in decoding order."""
    return [c for c in _FRONT if c in names] + [c for c in names if c not in _FRONT]


def _frame_columns(cols: dict[str, Any]) -> pd.DataFrame:
    return pd.DataFrame({c: cols[c] for c in _front_first(list(cols))})


def _table(acc: _Acc) -> pd.DataFrame | None:
    """The topic's table from its parts in message order (column blocks joined column-wise:
    each column's blocks are let go as it is joined, so a topic is held about twice at most).

    A topic whole in its :class:`ColumnStore` becomes a table over the store's own columns: built
    with pandas' default (``copy=True``) it was copied into one block per dtype, the store and its
    copy both alive at once (the 5-minute trial's tables are 84 MB, 59 MB of them the 1 kHz truth),
    and the copy on the heap, where its pages stay resident after the table is let go."""
    parts = ([acc.store.columns()] if acc.store is not None else []) + acc.parts + (
        [_frame(acc.rows)] if acc.rows else [])
    acc.store, acc.parts, acc.rows = None, [], []
    if not parts:
        return None
    blocks = [p for p in parts if isinstance(p, dict)]
    if len(blocks) == len(parts) and all(list(b) == list(blocks[0]) for b in blocks):
        parts.clear()
        names = _front_first(list(blocks[0]))
        cols = {str(k): blocks[0][k] if len(blocks) == 1 else np.concatenate([b.pop(k) for b in blocks])
                for k in names}
        blocks.clear()
        # the columns as they are (``copy=False``: one block per column, no consolidated copy):
        # a store's columns stay in their memory maps, and the table is never held twice
        return pd.DataFrame(cols, copy=False)
    frames = [_frame_columns(p) if isinstance(p, dict) else p for p in parts]
    return frames[0] if len(frames) == 1 else pd.concat(frames, ignore_index=True)


def _finish(src: LogSource, accs: Mapping[str, _Acc]) -> Ingested:
    tables: dict[str, pd.DataFrame] = {}
    aside: dict[str, AsideTable] = {}
    images: dict[str, ImageStream] = {}
    stats: dict[str, StreamStats] = {}
    reader_losses = list(src.losses())
    losses = list(reader_losses)
    notes = list(getattr(src, "notes", lambda: [])())
    types: dict[str, str] = {}
    spoiled = [t for t, acc in accs.items() if acc.spoiled or (acc.counted and (acc.parts or acc.rows))]
    if spoiled:
        raise SkipNotExact(f"skipped topics {spoiled} not reducible block by block")
    for topic, acc in accs.items():
        types[topic] = acc.msgtype
        t, log_t = _stamps(acc)
        if acc.counted:
            acc.store = None
            if acc.spool is not None and acc.spool.rows:
                aside[topic] = acc.spool.finish(_front_first(list(acc.spool.columns)))
        table = _table(acc)
        if table is not None:
            tables[topic] = table
        if acc.image and acc.refs:
            r = np.asarray(acc.refs, dtype=np.int64).reshape(-1, 3)
            refs = pd.DataFrame({"t_ns": np.asarray(acc.t, np.int64),
                                 "log_t_ns": np.asarray(acc.log_t, np.int64),
                                 "ref0": r[:, 0], "ref1": r[:, 1], "ref2": r[:, 2]})
            images[topic] = ImageStream(acc.msgtype, acc.encoding, refs)
            tables[topic] = refs[["t_ns", "log_t_ns"]].copy()
        if acc.fail:
            losses.append(Loss(topic, acc.fail, min(acc.fail_t), max(acc.fail_t),
                               acc.error or "decode failed"))
        if not len(t) and not acc.fail:
            notes.append(f"{topic}: empty topic (no messages)")
        stats[topic] = stream_stats(topic, acc.msgtype, t, log_t,
                                    tables.get(topic) if topic not in images else None, acc.fail,
                                    acc.non_finite if acc.counted else None)
        del t, log_t
    for topic, (msgtype, df) in src.direct_tables().items():
        types[topic] = msgtype
        if "ref0" in df:
            images[topic] = ImageStream(msgtype, "file", df[["t_ns", "log_t_ns", "ref0", "ref1", "ref2"]])
            tables[topic] = df[["t_ns", "log_t_ns"]].copy()
        else:
            tables[topic] = df
        stats[topic] = stream_stats(topic, msgtype, df["t_ns"].to_numpy(np.int64),
                                    df["log_t_ns"].to_numpy(np.int64),
                                    None if "ref0" in df else df, 0)
    if hasattr(src, "declared_topics"):
        for topic, (_n, msgtype) in src.declared_topics().items():
            if topic not in stats:  # listed by metadata.yaml, but no readable file holds it
                types[topic] = normalize_type(msgtype)
                stats[topic] = stream_stats(topic, types[topic], np.zeros(0, np.int64),
                                            np.zeros(0, np.int64), None, 0)
        losses.extend(_declared_residual(src, stats, reader_losses))
    calib = src.calibration() if hasattr(src, "calibration") else None
    return Ingested(str(src.path), src.format, src.metadata(), types, tables, images, stats,
                    losses, notes, calib, aside=aside)


def _declared_residual(src: Any, stats: Mapping[str, StreamStats],
                       losses: list[Loss]) -> list[Loss]:
    """Messages metadata.yaml promises but no file delivered (missing or cut split files)."""
    out = []
    t0, t1 = src.damaged_range()
    for topic, (n, _type) in src.declared_topics().items():
        have = stats[topic].count + stats[topic].decode_failures if topic in stats else 0
        counted = sum(loss.count for loss in losses if loss.topic == topic and loss.count > 0)
        if n > have + counted:
            out.append(Loss(topic, n - have - counted, t0, t1,
                            f"metadata.yaml declares {n} messages, {have} found"))
    return out


def path_of(ing: Ingested) -> Path:
    return Path(ing.source)


__all__ = ["ImageStream", "Ingested", "ingest_source", "stamp_ns"]
