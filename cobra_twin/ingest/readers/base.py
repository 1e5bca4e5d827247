"""The log-source plug point: what every format reader hands to ingest.

A reader yields raw messages (bytes as stored, plus a reference that lets the image
index fetch that one message again later) and says what it could not read as
:class:`Loss` records. Decoding bytes into rows is not the reader's job; it only
provides a per-channel ``decode`` callable built from the file's own definitions.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import pandas as pd


class Loss(NamedTuple):
    """Messages (or a part of the file) that could not be read.

    ``count`` is -1 and times are None where the file does not say.
    """

    topic: str
    # the field shadows tuple.count (mypy: incompatible override); renaming it would break callers
    count: int  # type: ignore[assignment]
    t_first_ns: int | None
    t_last_ns: int | None
    reason: str


class Channel(NamedTuple):
    """One stream of the log.

    ``encoding`` is 'cdr', 'ros1' or 'json'. ``decode`` turns the stored bytes into a
    message object with attribute access, or is None when no definition could be found;
    ``decode_error`` then says why.
    """

    id: int
    topic: str
    msgtype: str
    encoding: str
    decode: Callable[[bytes | memoryview], object] | None
    decode_error: str | None = None
    declared_count: int | None = None


class RawMessage(NamedTuple):
    """A stored message: channel id, log time (ns), payload bytes, fetch reference."""

    channel_id: int
    log_t_ns: int
    data: bytes | memoryview
    ref: tuple[int, int, int]


class RawBlock(NamedTuple):
    """The messages of one channel inside one chunk, located by the chunk's message index:
    payload ``k`` is ``buf[starts[k] : starts[k] + lengths[k]]``, logged at ``log_t_ns[k]``,
    in file order. ``pos``: the chunk's file offset (a message's fetch reference is
    ``(pos, starts[k] - header, lengths[k] + header)`` as :meth:`message` gives it)."""

    channel_id: int
    log_t_ns: Any  # (n,) int64
    starts: Any  # (n,) int64 offsets into buf
    lengths: Any  # (n,) int64
    buf: memoryview
    pos: int
    header: int  # bytes of record body before the payload

    def message(self, k: int) -> RawMessage:
        """Message ``k`` of the block as the per-message reader yields it."""
        s, n = int(self.starts[k]), int(self.lengths[k])
        return RawMessage(self.channel_id, int(self.log_t_ns[k]), self.buf[s : s + n],
                          (self.pos, s - self.header, n + self.header))


class LogSource(Protocol):
    """A readable log (one trial). Readers must never raise on damaged content while
    iterating: they record a :class:`Loss` and carry on."""

    format: str
    path: Path

    @property
    def channels(self) -> Mapping[int, Channel]: ...

    def metadata(self) -> dict[str, str]: ...

    def messages(self) -> Iterator[RawMessage]: ...

    def direct_tables(self) -> dict[str, tuple[str, pd.DataFrame]]:
        """Tables the format already stores as columns (topic -> (msgtype, frame))."""
        ...

    def losses(self) -> list[Loss]: ...

    def close(self) -> None: ...


class ImageFetcher(Protocol):
    """Fetches the stored bytes of one image message again, by its reference."""

    def fetch(self, topic: str, ref: tuple[int, int, int]) -> tuple[str, bytes]:
        """Return ``(encoding, payload)``: encoding 'cdr' | 'ros1' | 'file'."""
        ...

    def close(self) -> None: ...
