"""A table set aside: moved out of memory into a temporary file, read back whole when asked for.

For a table one late reader wants and the stages before it do not: an analysis's contact truth
(the simulator's 1 kHz per-link states and forces, 0.12 MB per log second) is read only by the
contact scoring, after the estimate and the contacts, and held in memory it sat under both
stages' peaks. Each column is written as it is (its dtype and bytes, to a
:class:`~cobra_twin.spool.Spool`), so the table read back is the one set aside, bit for bit;
only tables of plain numeric and bool columns on a default index can be set aside
(:func:`can_set_aside`). A reader that wants a few of its columns as one array (the scoring:
the states and the forces) reads them from the file one at a time into that array
(:meth:`AsideTable.stacked`), the table staying aside: neither the table nor a copy of it is
ever in memory.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, DTypeLike, NDArray

from cobra_twin.spool import Rows, Spool


def can_set_aside(df: pd.DataFrame) -> bool:
    """Whether ``df`` reads back exactly from its columns alone: unique string names, a default
    ``RangeIndex`` and numpy numeric or bool columns (no objects, strings or extension types)."""
    index = df.index
    plain_index = isinstance(index, pd.RangeIndex) and index.start == 0 and index.step == 1
    names_ok = all(isinstance(c, str) for c in df.columns) and df.columns.is_unique
    return plain_index and names_ok and all(
        isinstance(dt, np.dtype) and (dt.kind in "biuf") for dt in df.dtypes)


class AsideTable:
    """One table in a temporary file (removed when read back or closed): :meth:`take_back` once.

    Made from a table in memory (``AsideTable(df)``), or from one written block by block
    without ever being whole in memory (:class:`AsideSpool`: ``spooled``, its spool and its
    columns' rows in the table's order)."""

    def __init__(self, df: pd.DataFrame | None,
                 spooled: tuple[Spool, dict[str, Rows]] | None = None) -> None:
        if df is not None:
            if not can_set_aside(df):
                raise ValueError("only tables of numeric or bool columns on a default index can be set aside")
            spool = Spool("cobra-twin-aside-")
            cols = {}
            for name in (str(c) for c in df.columns):  # a column at a time, as it is
                col = df[name].to_numpy()
                cols[name] = Rows(spool, (), col.dtype)
                cols[name].append(col)
            spooled = spool, cols
        elif spooled is None:
            raise ValueError("an aside table is made of a table or of a spool's columns")
        # (a table never taken back, its trial dropped, e.g. when a stage raised: the spool's
        # finalizer closes its file)
        self._spool: Spool | None = spooled[0]
        self._cols = spooled[1]

    @property
    def columns(self) -> tuple[str, ...]:
        """The table's column names, in order."""
        return tuple(self._cols)

    def stacked(self, names: Sequence[str], dtype: DTypeLike,
                rows: tuple[int, int] | None = None) -> NDArray[np.generic]:
        """The columns ``names`` as one (N, K) array of ``dtype`` (Fortran order, as pandas'
        ``df[names].to_numpy(dtype)``), read from the file a column at a time; the table stays
        aside (:meth:`take_back` later still gives it whole). ``rows`` ``(a, b)``: only the rows
        ``a:b`` of each column are read (N = b - a; ``0 <= a <= b <=`` the table's length).

        Raises
        ------
        ValueError
            The table was taken back or closed, or ``rows`` are outside the table's.
        KeyError
            A name is not one of :attr:`columns`.
        """
        if self._spool is None:
            raise ValueError("this table was already taken back")
        return stack_columns(lambda name: self._cols[name].read(rows), names, dtype)

    def take_back(self) -> pd.DataFrame:
        """The table as it was set aside (its columns read back in order); the file is removed."""
        if self._spool is None:
            raise ValueError("this table was already taken back")
        spool, self._spool = self._spool, None
        try:
            cols = {name: rows.read() for name, rows in self._cols.items()}
        finally:
            spool.close()
        return pd.DataFrame(cols, copy=False)

    def close(self) -> None:
        """Drop the table without reading it back."""
        if self._spool is not None:
            self._spool.close()
            self._spool = None


def stack_columns(column: Callable[[str], NDArray[np.generic]], names: Sequence[str],
                  dtype: DTypeLike) -> NDArray[np.generic]:
    """The columns ``column(name)`` for ``names``, each (N,), cast to ``dtype`` into one (N, K)
    array in Fortran order (each column contiguous, as ``DataFrame.to_numpy`` gives), one column
    held beside it at a time."""
    if not names:
        raise ValueError("no columns to stack")
    first = column(names[0])
    out = np.empty((len(first), len(names)), dtype=dtype, order="F")
    out[:, 0] = first
    del first
    for j, name in enumerate(names[1:], start=1):
        out[:, j] = column(name)
    return out


class AsideSpool:
    """A table written to a temporary file a block of rows at a time, never whole in memory,
    then made an :class:`AsideTable` (:meth:`finish`): the same table, bit for bit, as
    ``AsideTable(df)`` of the blocks' columns concatenated.

    The blocks go to the spool's file as they come (each column's bytes of a block one after
    the other); the table made by :meth:`finish` reads each column back from its pieces, in
    block order, from that same file. Only 1-D numeric or bool columns of one dtype across the
    blocks are taken (:meth:`append` says False, and keeps nothing of the block, otherwise).
    """

    def __init__(self) -> None:
        self._spool: Spool | None = Spool("cobra-twin-spool-")
        self._cols: dict[str, Rows] = {}  # per column, its rows, in the first block's order
        self.rows = 0

    @property
    def columns(self) -> tuple[str, ...]:
        """The spooled columns' names, in the first block's order."""
        return tuple(self._cols)

    def append(self, block: Mapping[str, ArrayLike]) -> bool:
        """Write one block (name -> (m,) array, all of one length m) after the others; False
        when its columns, their dtypes or their shapes are not those of the first block's."""
        spool = self._spool
        if spool is None:
            raise ValueError("this spool was already finished")
        cols = {str(k): np.ascontiguousarray(v) for k, v in block.items()}
        m = len(next(iter(cols.values()))) if cols else 0
        kinds = {k: a.dtype for k, a in cols.items()}
        known = {k: r.dtype for k, r in self._cols.items()}
        if not cols or any(a.shape != (m,) or a.dtype.kind not in "biuf" for a in cols.values()) or (
                known and kinds != known) or (known and list(kinds) != list(known)):
            return False
        for k, a in cols.items():
            self._cols.setdefault(k, Rows(spool, (), a.dtype)).append(a)
        self.rows += m
        return True

    def finish(self, names: Sequence[str]) -> AsideTable:
        """The table of the blocks' columns in the order ``names`` (the columns appended, each
        once), set aside; the spool hands its file to the table.

        Raises
        ------
        ValueError
            ``names`` are not the blocks' columns, or the spool was finished already.
        """
        spool = self._spool
        if spool is None:
            raise ValueError("this spool was already finished")
        if sorted(names) != sorted(self._cols) or len(set(names)) != len(names):
            raise ValueError(f"columns {list(names)} are not the spooled {list(self._cols)}")
        self._spool = None
        return AsideTable(None, (spool, {name: self._cols[name] for name in names}))
