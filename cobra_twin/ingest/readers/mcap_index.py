"""A decompressed MCAP chunk laid out by its message indexes, column-wise.

A chunk's Message Index records (one per channel, written after the chunk) give the offset of
every message record inside the chunk. When those offsets, with the records between them,
tile the chunk exactly, the messages of each channel can be taken as arrays (log times,
payload offsets and lengths) instead of being walked record by record. Anything that does
not check out (an offset that is not a message record of that channel, overlapping records,
a message between the indexed ones) gives None, and the reader walks the chunk as before.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from cobra_twin.ingest.readers import mcap_records as rec

#: bytes of a message record's body before its payload: channel u16, sequence u32, log and
#: publish time u64
MSG_HEADER = 22
_REC = 9  # opcode u8 + length u64


class ChannelRun(NamedTuple):
    """One channel's messages in a chunk, in file order: (n,) int64 arrays."""

    channel_id: int
    log_t_ns: Any
    starts: Any  # payload offsets in the chunk
    lengths: Any  # payload lengths


class IndexedChunk(NamedTuple):
    """``others``: (start, length) of the non-message record bodies (schemas, channels, ...)
    between the indexed messages, with their opcodes; ``runs``: the channels in the order of
    their first message."""

    others: list[tuple[int, int, int]]
    runs: list[ChannelRun]


def _gather(arr: Any, at: Any, width: int, dtype: str) -> Any:
    """Little-endian integers of ``width`` bytes at offsets ``at`` of the byte array ``arr``."""
    return arr[at[:, None] + np.arange(width)].view(dtype).ravel()


def indexed_chunk(data: bytes | memoryview, index: dict[int, Any]) -> IndexedChunk | None:
    """The chunk's messages by channel, from its message index ``{channel_id: record offsets}``;
    None when the index does not describe the chunk exactly."""
    groups = [(cid, np.asarray(o, np.int64)) for cid, o in index.items() if len(o)]
    if not groups:
        return None
    arr = np.frombuffer(data, np.uint8)
    n = len(arr)
    offs = np.concatenate([o for _, o in groups])
    owner = np.repeat(np.array([c for c, _ in groups], np.int64), [len(o) for _, o in groups])
    order = np.argsort(offs, kind="stable")
    offs, owner = offs[order], owner[order]
    if offs[0] < 0 or offs[-1] + _REC + MSG_HEADER > n or np.any(np.diff(offs) <= 0):
        return None
    if np.any(arr[offs] != rec.OP_MESSAGE):
        return None
    lens = _gather(arr, offs + 1, 8, "<u8")
    if np.any(lens < MSG_HEADER) or np.any(lens > n):
        return None
    body = offs + _REC
    ends = body + lens.astype(np.int64)
    if ends[-1] > n or np.any(ends[:-1] > offs[1:]):
        return None
    if np.any(_gather(arr, body, 2, "<u2") != owner):
        return None
    others = _between(data, offs, ends, n)
    if others is None:
        return None
    log_t = _gather(arr, body + 6, 8, "<u8").astype(np.int64)
    runs = []
    for cid, _ in sorted(groups, key=lambda g: int(g[1].min())):
        sel = owner == cid
        runs.append(ChannelRun(cid, log_t[sel], body[sel] + MSG_HEADER,
                               lens[sel].astype(np.int64) - MSG_HEADER))
    return IndexedChunk(others, runs)


def _between(data: bytes | memoryview, offs: Any, ends: Any, n: int) -> list[tuple[int, int, int]] | None:
    """The records in the spans the indexed messages leave free, as (opcode, body start,
    body length); None if a span does not parse into whole records or holds a message."""
    starts = np.concatenate([[0], ends])
    stops = np.concatenate([offs, [n]])
    out: list[tuple[int, int, int]] = []
    view = memoryview(data)
    for a, b in zip(starts[starts < stops].tolist(), stops[starts < stops].tolist(), strict=True):
        covered = a
        for op, start, length in rec.iter_chunk_records(view[a:b]):
            if op == rec.OP_MESSAGE:
                return None
            out.append((op, a + start, length))
            covered = a + start + length
        if covered != b:
            return None
    return out
