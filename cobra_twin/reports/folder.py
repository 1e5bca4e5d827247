"""A result folder read back for a report: its documents and tables, nothing re-run.

Reports read the folder that ``analyze`` wrote (the layout of ``pipeline.results``), never
the analysis objects, so ``cobra-twin report DIR`` rebuilds a report years later from the
saved results alone. A table the folder lacks is ``None``; the report says it is missing.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import pandas as pd

from cobra_twin.errors import ReportError

COMPLETE_MARKER = ".complete"
RUN_SOURCES = ("mocap", "estimate", "twin")


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ReportError(f"cannot read {path}: {err}; rerun analyze to write it again") from err
    if not isinstance(doc, dict):
        raise ReportError(f"{path} holds {type(doc).__name__}, not a JSON object; rerun analyze")
    return doc


def is_result_folder(path: Path) -> bool:
    """Whether ``path`` is a complete trial result folder (``metrics.json`` and the marker)."""
    return (path / "metrics.json").is_file() and (path / COMPLETE_MARKER).exists()


@dataclass(frozen=True)
class TrialResults:
    """One trial's result folder (``path``), read lazily: documents once, tables on first use.

    Each table is read once and shared by every section that draws it (the page draws the runs
    in four sections: reading them each time held several copies of the same whole-trial
    tables at once); the frames handed out are the cached ones, not to be changed in place.
    A section that draws a few columns of a wide table asks for those alone (``columns``): the
    runs are a hundred columns wide, and the page held all of them for the whole trial while
    it drew four of them (124 MB on a 120 s trial where the columns drawn take 2 MB).

    A figure's series are read with :meth:`read` instead: afresh, those columns alone, and not
    kept, so each figure's whole-trial columns are freed (the figure keeps a bounded envelope
    of them) before the next figure reads its own.
    """

    path: Path
    _tables: dict[tuple[str, tuple[str, ...] | None], pd.DataFrame | None] = field(
        default_factory=dict, compare=False, repr=False)

    @classmethod
    def open(cls, path: str | Path) -> TrialResults:
        """Raises ReportError when ``path`` is not a complete result folder."""
        p = Path(path)
        if not (p / "metrics.json").is_file():
            raise ReportError(f"{p} has no metrics.json: not a trial result folder (give a folder analyze wrote)")
        if not (p / COMPLETE_MARKER).exists():
            raise ReportError(f"{p} lacks its {COMPLETE_MARKER} marker: the run that wrote it did not finish; "
                              f"rerun analyze")
        return cls(p)

    @cached_property
    def metrics(self) -> dict[str, Any]:
        return _read_json(self.path / "metrics.json")

    @cached_property
    def diagnostics(self) -> dict[str, Any]:
        p = self.path / "diagnostics.json"
        return _read_json(p) if p.is_file() else {}

    def has_table(self, name: str) -> bool:
        """Whether the folder holds ``<name>.parquet`` (without reading it)."""
        return (self.path / f"{name}.parquet").is_file()

    def columns(self, name: str) -> list[str]:
        """The column names of ``<name>.parquet`` from its schema alone (empty when not written)."""
        import pyarrow.parquet as pq  # type: ignore[import-untyped]  # pyarrow ships no type stubs

        p = self.path / f"{name}.parquet"
        if not p.is_file():
            return []
        try:
            return [str(c) for c in pq.read_schema(p).names if not str(c).startswith("__index_level_")]
        except (OSError, ValueError) as err:
            raise ReportError(f"cannot read the schema of {p}: {err}; rerun analyze") from err

    def table(self, name: str, columns: Sequence[str] | None = None) -> pd.DataFrame | None:
        """``<name>.parquet`` of the folder (read on first use, then shared: do not modify it),
        or None when it was not written. ``columns``: only those of the table's columns (the
        ones it has, in the order given); None reads every column."""
        key = (name, None if columns is None else tuple(columns))
        if key not in self._tables:
            self._tables[key] = self._read(name, None if columns is None else
                                           [c for c in columns if c in set(self.columns(name))])
        return self._tables[key]

    def read(self, name: str, columns: Sequence[str]) -> pd.DataFrame | None:
        """The ``columns`` of ``<name>.parquet`` it has (in the order given), read afresh and not
        kept (a figure's series; :meth:`table` shares what several sections draw), or None when
        the table was not written."""
        have = set(self.columns(name))
        return self._read(name, [c for c in columns if c in have])

    def first(self, name: str, column: str) -> Any:
        """The first value of ``column`` of ``<name>.parquet`` (None: no such table, column or row),
        without making a Python object of every row (e.g. a text column repeated on each row)."""
        import pyarrow.parquet as pq

        if column not in self.columns(name):
            return None
        try:
            with pq.ParquetFile(self.path / f"{name}.parquet") as f:
                col = f.read(columns=[column], use_threads=False).column(column)
        except (OSError, ValueError) as err:
            raise ReportError(f"cannot read {name}.parquet in {self.path}: {err}; rerun analyze") from err
        return col[0].as_py() if len(col) else None

    def _read(self, name: str, columns: list[str] | None) -> pd.DataFrame | None:
        """Read on this thread alone, and Arrow's freed pages handed back at once: its default pool
        (mimalloc) kept several times the columns' size resident per read."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        p = self.path / f"{name}.parquet"
        if not p.is_file():
            return None
        try:
            with pq.ParquetFile(p) as f:
                table = f.read(columns=columns, use_threads=False, use_pandas_metadata=True)
            frame: pd.DataFrame = table.to_pandas()
        except (OSError, ValueError) as err:
            raise ReportError(f"cannot read {p}: {err}; rerun analyze") from err
        del table
        pa.default_memory_pool().release_unused()
        return frame

    @property
    def trial_id(self) -> str:
        return str(self.metrics.get("trial_id", self.path.name))

    @property
    def t0_ns(self) -> int | None:
        t0 = self.metrics.get("t0_ns")
        return int(t0) if isinstance(t0, int) else None

    def section(self, name: str) -> Mapping[str, Any]:
        """A ``metrics.json`` section as a mapping (empty when absent or not an object)."""
        s = self.metrics.get(name)
        return s if isinstance(s, dict) else {}

    @property
    def headline(self) -> Mapping[str, Any]:
        """The headline source's locomotion summary (empty when none was measured)."""
        loc = self.section("locomotion")
        by = loc.get("by_source") or {}
        s = by.get(loc.get("pose_source")) if isinstance(by, dict) else None
        return s if isinstance(s, dict) else {}

    def runs(self, columns: Sequence[str] | None = None) -> dict[str, pd.DataFrame]:
        """The runs written (``run_<source>.parquet``), by source (``columns`` as :meth:`table`)."""
        return {s: t for s in RUN_SOURCES if (t := self.table(f"run_{s}", columns)) is not None}
