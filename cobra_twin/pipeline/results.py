"""One writer for every result folder, with one schema whichever verb wrote it.

A result folder holds, by fixed names (each written only where the verb computed it):

==========================  ================================================================
``metrics.json``            the figures: ``schema``, ``verb``, ``trial_id``, ``source``, ``t0_ns``
                            and the verb's sections (``verdict``, ``locomotion``, ``estimate``,
                            ``contacts``, ``notes``)
``diagnostics.json``        what the estimator and ingest saw (filter, VO, roles, validation)
``trajectory_tum.txt``      the head estimate, TUM (absolute seconds, xyzw)
``cycles.parquet``          one row per steady gait cycle and head source
``contact_events.parquet``  onsets and lift-offs per link
``contact_timeline.parquet``  per-link contact state and force over time
``run_<source>.parquet``    a run (joints, head, centre of mass, links) per head source
                            (``mocap``, ``estimate``; ``twin`` for a replay), columns of
                            :mod:`cobra_twin.locomotion.run_table`; scalars in ``metrics.json``
                            ``runs``
``power.parquet`` ...       what reports draw over time (:mod:`cobra_twin.pipeline.series`:
                            ``power``, ``head_advance``, ``estimate_error``, ``contact_truth``)
``replay_cycles.parquet``   one row per steady cycle of a replay: twin against hardware (the gap,
                            :mod:`cobra_twin.replay.gap`)
==========================  ================================================================

Every table carries ``t_ns`` (int64 ns on the log's clock) for each instant it holds, plus
``t_s`` (seconds since ``t0_ns``, which ``metrics.json`` gives); columns carry their unit
(``_m``, ``_s``, ``_n``, ``_j``, ``_deg``, ...). The folder is written to a temporary
sibling and moved into place when complete (``.complete`` marker), so an interrupted or
failed run never leaves a mix of old and new results.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import pandas as pd

from cobra_twin.errors import ConfigError
from cobra_twin.jsonio import to_jsonable
from cobra_twin.locomotion.run import Run
from cobra_twin.locomotion.run_table import run_table_blocks

SCHEMA = "cobra-twin/result/1"
COMPLETE_MARKER = ".complete"
TABLES = ("cycles", "contact_events", "contact_timeline", "run_mocap", "run_estimate", "run_twin",
          "replay_cycles", "power", "head_advance", "estimate_error", "contact_truth")
DOCUMENTS = ("metrics", "diagnostics")
#: rows per Parquet row group of a result table: the writer encodes and flushes one group at a
#: time, so its buffers are those of one group, not of the whole table. A run table's group (104
#: columns) is built as one DataFrame and converted to Arrow whole: writing a 5-minute trial's run
#: rose 27-33 MB above the stage in groups of 16384 rows, 20-22 MB in 8192, 11-17 MB in 4096.
#: The report and the viewer read the run tables back in no more memory in groups of this size: through
#: Arrow's mimalloc pool, 4096-row groups had made them peak 15-20 MB higher than 16384, but
#: with Arrow on the system allocator (``cobra_twin/__init__``) their peaks on the 5-minute
#: trial's folder were the same (report 351-354 MB, recording 387-394 MB either way). Readers
#: see the same table whatever the grouping.
ROW_GROUP_ROWS = 4096


def check_out_dir(out: Path) -> None:
    """Refuse, before any work, an output path that cannot become a result folder.

    Raises
    ------
    ConfigError
        ``out`` is an existing file, or its nearest existing ancestor is not a writable folder.
    """
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is an existing file; give a folder")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"--out {out}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: {probe} is not writable")


def check_cache_dir(cache: Path | None, flag: str = "--cache-dir") -> None:
    """Refuse, before any work, a cache path that is a file or cannot be written.

    Raises
    ------
    ConfigError
        ``cache`` is an existing file, or its nearest existing ancestor is not a writable folder.
    """
    if cache is None:
        return
    try:
        check_out_dir(cache)
    except ConfigError as err:
        raise ConfigError(str(err).replace("--out", flag, 1)) from None


def with_clock(df: pd.DataFrame, t0_ns: int) -> pd.DataFrame:
    """A table stamped ``t_s`` (seconds since ``t0_ns``) with ``t_ns`` added in front.

    The new frame shares ``df``'s columns (pandas' copy-on-write keeps ``df`` as it was)."""
    out = df.copy(deep=False)
    if "t_ns" not in out.columns and "t_s" in out.columns:
        out.insert(0, "t_ns", t0_ns + np.rint(out["t_s"].to_numpy(np.float64) * 1e9).astype(np.int64))
    return out


class ResultWriter:
    """Lays out one result folder (see the module docstring); use as a context manager.

    On a clean exit the temporary folder replaces ``out``; on an exception it is removed and
    ``out`` is left as it was.
    """

    def __init__(self, out: Path, *, verb: str, trial_id: str, source: str, t0_ns: int | None) -> None:
        self.out = Path(out)
        self.head = {"schema": SCHEMA, "verb": verb, "trial_id": trial_id, "source": source, "t0_ns": t0_ns}
        self._tmp: Path | None = None

    def __enter__(self) -> ResultWriter:
        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
            self._tmp = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.", suffix=".part", dir=self.out.parent))
        except OSError as err:
            raise ConfigError(f"cannot write results into {self.out}: {err}") from err
        return self

    @property
    def path(self) -> Path:
        if self._tmp is None:
            raise ConfigError("ResultWriter used outside its 'with' block")
        return self._tmp

    def json(self, name: str, body: dict[str, Any]) -> Path:
        """Write ``<name>.json``; ``metrics`` gets the schema header in front."""
        if name not in DOCUMENTS:
            raise ConfigError(f"result document {name!r} is not one of {DOCUMENTS}")
        doc = {**self.head, **body} if name == "metrics" else body
        path = self.path / f"{name}.json"
        path.write_text(json.dumps(doc, indent=2, default=to_jsonable, allow_nan=True), encoding="utf-8")
        return path

    def table(self, name: str, df: pd.DataFrame) -> Path:
        """Write ``<name>.parquet``; a ``t_s`` column gets its absolute ``t_ns`` beside it."""
        path = self._table_path(name)
        self._clocked(df).to_parquet(path, index=False, row_group_size=ROW_GROUP_ROWS)
        return path

    def table_blocks(self, name: str, blocks: Iterable[pd.DataFrame]) -> Path:
        """Write ``<name>.parquet`` from consecutive row blocks of one table (same columns), one
        row group each, so that a long table is never whole in memory: the file reads back as
        :meth:`table` of the blocks' concatenation would have written it."""
        import pyarrow as pa  # type: ignore[import-untyped]  # pyarrow ships no type stubs
        import pyarrow.parquet as pq  # type: ignore[import-untyped]

        path = self._table_path(name)
        writer = None
        try:
            for df in blocks:
                part = pa.Table.from_pandas(self._clocked(df), preserve_index=False,
                                            schema=None if writer is None else writer.schema)
                if writer is None:
                    writer = pq.ParquetWriter(path, part.schema)
                writer.write_table(part)
                del part
        finally:
            if writer is not None:
                writer.close()
        if writer is None:
            raise ConfigError(f"result table {name!r} was given no rows to write")
        return path

    def run(self, source: str, run: Run) -> Path:
        """Write ``run_<source>.parquet``: :func:`~cobra_twin.locomotion.run_table.run_table` of
        ``run``, :data:`ROW_GROUP_ROWS` samples at a time (a run's table is its largest)."""
        return self.table_blocks(f"run_{source}", run_table_blocks(run, ROW_GROUP_ROWS))

    def _table_path(self, name: str) -> Path:
        if name not in TABLES:
            raise ConfigError(f"result table {name!r} is not one of {TABLES}")
        return self.path / f"{name}.parquet"

    def _clocked(self, df: pd.DataFrame) -> pd.DataFrame:
        t0 = self.head["t0_ns"]
        return with_clock(df, int(t0)) if isinstance(t0, int) else df

    def file(self, name: str) -> Path:
        """A path inside the folder for a file written by other code (TUM, PNG, HTML)."""
        return self.path / name

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        tmp, self._tmp = self._tmp, None
        if tmp is None:
            return
        if exc_type is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            return
        try:
            (tmp / COMPLETE_MARKER).write_text("", encoding="utf-8")
            old = None
            if self.out.exists():
                old = self.out.with_name(f".{self.out.name}.old")
                shutil.rmtree(old, ignore_errors=True)
                self.out.rename(old)
            tmp.rename(self.out)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        except OSError as err:
            shutil.rmtree(tmp, ignore_errors=True)
            raise ConfigError(f"cannot move the results into {self.out}: {err}") from err
