"""A table set aside: moved out of memory into a temporary file, read back whole when asked for.

For a table one late reader wants and the stages before it do not: an analysis's contact truth
(the simulator's 1 kHz per-link states and forces, 0.12 MB per log second) is read only by the
contact scoring, after the estimate and the contacts, and held in memory it sat under both
stages' peaks. Each column is written as it is (``numpy.save``: dtype, shape and bytes), so the
table read back is the one set aside, bit for bit; only tables of plain numeric and bool
columns on a default index can be set aside (:func:`can_set_aside`).
"""

from __future__ import annotations

import tempfile
import weakref
from typing import IO

import numpy as np
import pandas as pd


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
        for name in self._names:
            np.save(self._file, df[name].to_numpy(), allow_pickle=False)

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
