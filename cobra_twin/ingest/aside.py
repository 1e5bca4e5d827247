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
from collections.abc import Callable, Mapping, Sequence
from typing import IO

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, DTypeLike, NDArray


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
    without ever being whole in memory (:class:`AsideSpool`)."""

    def __init__(self, df: pd.DataFrame | None,
                 write: Callable[[IO[bytes]], dict[str, int]] | None = None) -> None:
        if df is not None and not can_set_aside(df):
            raise ValueError("only tables of numeric or bool columns on a default index can be set aside")
        self._file: IO[bytes] | None = tempfile.TemporaryFile(prefix="cobra-twin-aside-")
        # a table never taken back (its trial dropped, e.g. when a stage raised) closes its file
        self._closer = weakref.finalize(self, self._file.close)
        # where each column's .npy record starts in the file, in the table's column order
        self._offsets: dict[str, int] = {}
        if df is not None:
            for name in (str(c) for c in df.columns):
                self._offsets[name] = self._file.tell()
                np.save(self._file, df[name].to_numpy(), allow_pickle=False)
        elif write is not None:
            self._offsets = write(self._file)
        self._names = list(self._offsets)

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


class AsideSpool:
    """A table written to a temporary file a block of rows at a time, never whole in memory,
    then made an :class:`AsideTable` (:meth:`finish`): the same table, bit for bit, as
    ``AsideTable(df)`` of the blocks' columns concatenated.

    The blocks go to a spool file as they come (each column's bytes of a block one after the
    other); :meth:`finish` copies each column's pieces, in block order, into the table's file
    behind one ``.npy`` header, :data:`COPY_BYTES` at most in memory at a time, and removes
    the spool. Only 1-D numeric or bool columns of one dtype across the blocks are taken
    (:meth:`append` says False, and keeps nothing of the block, otherwise).
    """

    def __init__(self) -> None:
        self._file: IO[bytes] | None = tempfile.TemporaryFile(prefix="cobra-twin-spool-")
        self._closer = weakref.finalize(self, self._file.close)
        self._dtypes: dict[str, np.dtype[np.generic]] = {}
        self._pieces: dict[str, list[tuple[int, int]]] = {}  # per column: (offset, bytes) per block
        self.rows = 0

    @property
    def columns(self) -> tuple[str, ...]:
        """The spooled columns' names, in the first block's order."""
        return tuple(self._dtypes)

    def append(self, block: Mapping[str, ArrayLike]) -> bool:
        """Write one block (name -> (m,) array, all of one length m) after the others; False
        when its columns, their dtypes or their shapes are not those of the first block's."""
        f = self._file
        if f is None:
            raise ValueError("this spool was already finished")
        cols = {str(k): np.ascontiguousarray(v) for k, v in block.items()}
        m = len(next(iter(cols.values()))) if cols else 0
        kinds = {k: a.dtype for k, a in cols.items()}
        if not cols or any(a.shape != (m,) or a.dtype.kind not in "biuf" for a in cols.values()) or (
                self._dtypes and kinds != self._dtypes) or (self._dtypes and list(kinds) != list(self._dtypes)):
            return False
        self._dtypes = self._dtypes or kinds
        f.seek(0, 2)
        for k, a in cols.items():
            self._pieces.setdefault(k, []).append((f.tell(), a.nbytes))
            f.write(a.data)
        self.rows += m
        return True

    def finish(self, names: Sequence[str]) -> AsideTable:
        """The table of the blocks' columns in the order ``names`` (the columns appended, each
        once), set aside; the spool file is removed.

        Raises
        ------
        ValueError
            ``names`` are not the blocks' columns, or the spool was finished already.
        """
        f = self._file
        if f is None:
            raise ValueError("this spool was already finished")
        if sorted(names) != sorted(self._dtypes) or len(set(names)) != len(names):
            raise ValueError(f"columns {list(names)} are not the spooled {list(self._dtypes)}")
        self._file = None
        try:
            return AsideTable(None, lambda out: self._copy_columns(f, out, names))
        finally:
            f.close()

    def _copy_columns(self, spool: IO[bytes], out: IO[bytes], names: Sequence[str]) -> dict[str, int]:
        fmt = np.lib.format
        offsets = {}
        for name in names:
            dtype = self._dtypes[name]
            offsets[name] = out.tell()
            header = {"descr": fmt.dtype_to_descr(dtype), "fortran_order": False, "shape": (self.rows,)}
            try:
                fmt.write_array_header_1_0(out, header)
            except ValueError:  # a header too long for format 1.0 (as numpy.save falls back)
                fmt.write_array_header_2_0(out, header)
            for at, size in self._pieces[name]:
                spool.seek(at)
                while size > 0:
                    part = spool.read(min(size, COPY_BYTES))
                    out.write(part)
                    size -= len(part)
        return offsets


#: bytes of a spooled column copied at a time into its table's file (:meth:`AsideSpool.finish`)
COPY_BYTES = 1 << 20
