"""A table set aside: moved out of memory into a temporary file, read back whole when asked for.

For a table one late reader wants and the stages before it do not: an analysis's contact truth
(the simulator's 1 kHz per-link states and forces, 0.12 MB per log second) is read only by the
contact scoring, after the estimate and the contacts, and held in memory it sat under both
stages' peaks. Each column is written as it is (``numpy.save``: dtype, shape and bytes), so the
table read back is the one set aside, bit for bit; only tables of plain numeric and bool
columns on a default index can be set aside (:func:`can_set_aside`). A reader that wants a few
of its columns as one array (the scoring: the states and the forces) reads them from the file
one at a time into that array (:meth:`AsideTable.stacked`), the table staying aside: neither
the table nor a copy of it is ever in memory.
"""

from __future__ import annotations

import tempfile
import weakref
from collections.abc import Callable, Sequence
from typing import IO

import numpy as np
import pandas as pd
from numpy.typing import DTypeLike, NDArray


def can_set_aside(df: pd.DataFrame) -> bool:
    """Whether ``df`` reads back exactly from its columns alone: unique string names, a default
    ``RangeIndex`` and numpy numeric or bool columns (no objects, strings or extension types)."""
    index = df.index
    plain_index = isinstance(index, pd.RangeIndex) and index.start == 0 and index.step == 1
    names_ok = all(isinstance(c, str) for c in df.columns) and df.columns.is_unique
    return plain_index and names_ok and all(
        isinstance(dt, np.dtype) and (dt.kind in "biuf") for dt in df.dtypes)


class AsideTable:
    """One table in a temporary file (removed when read back or closed): :meth:`take_back` once."""

    def __init__(self, df: pd.DataFrame) -> None:
        if not can_set_aside(df):
            raise ValueError("only tables of numeric or bool columns on a default index can be set aside")
        self._names = [str(c) for c in df.columns]
        self._file: IO[bytes] | None = tempfile.TemporaryFile(prefix="cobra-twin-aside-")
        # a table never taken back (its trial dropped, e.g. when a stage raised) closes its file
        self._closer = weakref.finalize(self, self._file.close)
        self._offsets: dict[str, int] = {}  # where each column's .npy record starts in the file
        for name in self._names:
            self._offsets[name] = self._file.tell()
            np.save(self._file, df[name].to_numpy(), allow_pickle=False)

    @property
    def columns(self) -> tuple[str, ...]:
        """The table's column names, in order."""
        return tuple(self._names)

    def stacked(self, names: Sequence[str], dtype: DTypeLike,
                rows: tuple[int, int] | None = None) -> NDArray[np.generic]:
        """The columns ``names`` as one (N, K) array of ``dtype`` (Fortran order, as pandas'
        ``df[names].to_numpy(dtype)``), read from the file a column at a time; the table stays
        aside (:meth:`take_back` later still gives it whole). ``rows`` ``(a, b)``: only the rows
        ``a:b`` of each column are read (N = b - a; ``0 <= a <= b <=`` the table's length).

        Raises
        ------
        ValueError
            The table was taken back or closed.
        KeyError
            A name is not one of :attr:`columns`.
        """
        f = self._file
        if f is None:
            raise ValueError("this table was already taken back")

        def column(name: str) -> NDArray[np.generic]:
            f.seek(self._offsets[name])
            if rows is None:
                col: NDArray[np.generic] = np.lib.format.read_array(f, allow_pickle=False)
                return col
            version = np.lib.format.read_magic(f)
            fmt = np.lib.format
            shape, _, dt = (fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0)(f)
            a, b = rows
            if not 0 <= a <= b <= shape[0]:
                raise ValueError(f"rows {a}:{b} are outside the table's {shape[0]} rows")
            f.seek(a * dt.itemsize, 1)
            return np.frombuffer(f.read((b - a) * dt.itemsize), dtype=dt)

        return stack_columns(column, names, dtype)

    def take_back(self) -> pd.DataFrame:
        """The table as it was set aside (its columns read back in order); the file is removed."""
        if self._file is None:
            raise ValueError("this table was already taken back")
        f, self._file = self._file, None
        try:
            f.seek(0)
            cols = {name: np.load(f, allow_pickle=False) for name in self._names}
        finally:
            f.close()
        return pd.DataFrame(cols, copy=False)

    def close(self) -> None:
        """Drop the table without reading it back."""
        if self._file is not None:
            self._file.close()
            self._file = None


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
