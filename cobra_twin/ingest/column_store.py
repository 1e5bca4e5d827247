"""One topic's decoded columns, filled in place block after block, outside the C heap.

Ingest decodes a topic a block of messages at a time (:data:`cobra_twin.ingest.ingest.BLOCK`).
Keeping every block's columns until the end and joining them there held each topic twice at
the join, and left the blocks' freed pages in the middle of the heap, where the allocator
keeps them resident (on a 120 s trial 45 MB of such pages sat under the read's peak). A
:class:`ColumnStore` instead holds each column once, in an array of the topic's whole length
(the count the log's index declares, else grown by doubling), and numeric columns live in
anonymous memory maps: when the table is built from them and they are let go, their pages go
back to the kernel at once, whatever the heap looks like.

A store takes only blocks of the columns, dtypes and trailing shapes of its first one
(:meth:`ColumnStore.append` says False otherwise: the caller keeps such a block apart).
"""

from __future__ import annotations

import mmap
from collections.abc import Mapping
from typing import Any

import numpy as np

#: rows of a store whose topic's length the log does not declare, before it first doubles
FIRST_ROWS = 16384


def _array(rows: int, dtype: np.dtype[Any], tail: tuple[int, ...]) -> np.ndarray[Any, Any]:
    """An uninitialised (rows, *tail) array: in an anonymous memory map for numeric dtypes
    (unmapped when the last view of it dies), on the heap for objects."""
    if dtype.hasobject:
        return np.empty((rows, *tail), dtype)
    count = rows * int(np.prod(tail, dtype=np.int64))
    buf = mmap.mmap(-1, max(count * dtype.itemsize, 1))
    return np.frombuffer(buf, dtype, count).reshape((rows, *tail))


class ColumnStore:
    """The columns of a topic's blocks, in message order: ``columns()`` is ``{name: (n, ...)}``.

    Parameters
    ----------
    first : the topic's first decoded block (name -> (m, ...) array, all of one length m).
    expected_rows : the number of messages the log declares for the topic, or None.
    """

    def __init__(self, first: Mapping[str, Any], expected_rows: int | None) -> None:
        arrays = {k: np.asarray(v) for k, v in first.items()}
        self._kinds = {k: (a.dtype, a.shape[1:]) for k, a in arrays.items()}
        m = len(next(iter(arrays.values())))
        rows = max(expected_rows or FIRST_ROWS, m)
        self._cols = {k: _array(rows, a.dtype, a.shape[1:]) for k, a in arrays.items()}
        self._n = 0
        self._put(arrays, m)

    @property
    def rows(self) -> int:
        return self._n

    def append(self, block: Mapping[str, Any]) -> bool:
        """Add a block after the others; False (nothing added) when its columns, dtypes or
        trailing shapes are not the store's."""
        arrays = {k: np.asarray(v) for k, v in block.items()}
        if list(arrays) != list(self._kinds) or any(
                (a.dtype, a.shape[1:]) != self._kinds[k] for k, a in arrays.items()):
            return False
        m = len(next(iter(arrays.values())))
        if self._n + m > len(next(iter(self._cols.values()))):
            self._grow(self._n + m)
        self._put(arrays, m)
        return True

    def columns(self) -> dict[str, Any]:
        """The filled rows of every column (views of the store: it lives as long as they do)."""
        return {k: a[: self._n] for k, a in self._cols.items()}

    def _put(self, arrays: Mapping[str, Any], m: int) -> None:
        for k, a in arrays.items():
            self._cols[k][self._n : self._n + m] = a
        self._n += m

    def _grow(self, need: int) -> None:
        rows = max(need, 2 * len(next(iter(self._cols.values()))))
        for k, (dtype, tail) in self._kinds.items():
            bigger = _array(rows, dtype, tail)
            bigger[: self._n] = self._cols[k][: self._n]
            self._cols[k] = bigger
