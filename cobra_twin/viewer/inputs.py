"""What a recording is drawn from, read back from a saved result folder (and its log for images).

A result folder (``pipeline.results``) holds the hardware runs (``run_<source>.parquet``, their
scalars in ``metrics.json`` ``runs``), the inferred contacts (``contact_timeline.parquet``)
and, once a trial has been replayed, the twin's run (``run_twin.parquet``). The stereo
images are not copied into results: they are decoded from the log ``metrics.json`` names as
its ``source`` (or the one given), when that log can be read.

The runs are not read whole: a run table is a hundred columns wide and the recording draws
about thirty of them (joint angles and torques, the head pose), a few at a time. A run is a
:class:`StoredRun` (its Parquet file, read by columns when the recording asks for them) or a
:class:`HeldRun` (a :class:`Run` already in memory, e.g. a replay just run); both answer
:class:`RunColumns`. Reading the three runs of a 120 s trial whole held 113 MB during the
recording (37 MB at 20 s); the columns of one group at a time hold 19 x 8 B per sample.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import CobraTwinError, ReportError
from cobra_twin.ingest import ImageIndex, open_trial
from cobra_twin.locomotion.run import Run
from cobra_twin.locomotion.run_table import run_table

TWIN_SOURCE = "twin"
F64 = NDArray[np.float64]
#: the head pose's columns in a run table (``locomotion.run_table``): position, then xyzw
HEAD_POSE = ("head_x_m", "head_y_m", "head_z_m", "head_qx", "head_qy", "head_qz", "head_qw")


def joint_columns(signal: str, n_joints: int) -> list[str]:
    """A joint signal's columns in a run table: ``q`` -> ``q_01_rad`` .., ``tau`` -> ``tau_01_nm`` .."""
    unit = {"q": "rad", "tau": "nm"}[signal]
    return [f"{signal}_{k + 1:02d}_{unit}" for k in range(n_joints)]


class RunColumns(Protocol):
    """A run whose columns (named as in ``locomotion.run_table``) are read when asked for.

    ``t_ns`` (N,) int64 stamps on the log's clock; ``block(names)`` (N, len(names)) float64.
    """

    @property
    def name(self) -> str: ...

    @property
    def n_joints(self) -> int: ...

    @property
    def n_links(self) -> int: ...

    @property
    def t_ns(self) -> NDArray[np.int64]: ...

    def has(self, names: Sequence[str]) -> bool: ...

    def block(self, names: Sequence[str]) -> F64: ...


def read_columns(path: Path, names: Sequence[str]) -> list[NDArray[Any]]:
    """The columns ``names`` of the Parquet file ``path``, one array each (copies: nothing of
    the Arrow table outlives the call).

    Read on this thread alone, and what Arrow's pool freed is handed back at once: its default
    pool (mimalloc) keeps freed pages per thread, 14 MB resident after reading 19 columns of a
    120 s run (1.7 MB of data).
    """
    import pyarrow as pa  # type: ignore[import-untyped]  # pyarrow ships no type stubs
    import pyarrow.parquet as pq  # type: ignore[import-untyped]  # pyarrow ships no type stubs

    try:
        with pq.ParquetFile(path) as f:
            table = f.read(columns=list(names), use_threads=False)
    except (OSError, ValueError) as err:
        raise ReportError(f"{path}: cannot read the columns {list(names)[:3]} ({err}); rerun analyze") from err
    out = [np.array(table.column(c).to_numpy()) for c in names]
    del table
    pa.default_memory_pool().release_unused()
    return out


def duration_s(run: RunColumns) -> float:
    """First to last stamp of ``run``, s."""
    return float(run.t_ns[-1] - run.t_ns[0]) * 1e-9


@dataclass(frozen=True)
class StoredRun:
    """A run of a result folder (``run_<source>.parquet`` and its ``metrics.json`` header),
    read a group of columns at a time (:meth:`block`); its stamps are read once."""

    path: Path
    header: Mapping[str, Any]

    @property
    def name(self) -> str:
        return str(self.header.get("name", self.path.stem))

    @property
    def n_joints(self) -> int:
        return int(self.header["n_joints"])

    @property
    def n_links(self) -> int:
        return int(self.header["n_links"])

    @cached_property
    def _names(self) -> frozenset[str]:
        import pyarrow.parquet as pq

        try:
            return frozenset(str(c) for c in pq.read_schema(self.path).names)
        except (OSError, ValueError) as err:
            raise ReportError(f"{self.path}: cannot read the run's schema ({err}); rerun analyze") from err

    def has(self, names: Sequence[str]) -> bool:
        return all(c in self._names for c in names)

    @cached_property
    def t_ns(self) -> NDArray[np.int64]:
        t: NDArray[np.int64] = self._read(["t_ns"])[0].astype(np.int64, copy=False)
        if len(t) < 2 or np.any(np.diff(t) <= 0):
            raise ReportError(f"{self.path}: {len(t)} stamps, not strictly increasing; rerun analyze")
        return t

    def block(self, names: Sequence[str]) -> F64:
        cols = self._read(list(names))
        out = np.empty((len(cols[0]) if cols else 0, len(cols)))
        for k, c in enumerate(cols):
            out[:, k] = c
        return out

    def _read(self, names: list[str]) -> list[NDArray[Any]]:
        missing = [c for c in names if c not in self._names]
        if missing:
            raise ReportError(f"{self.path} lacks the columns {missing[:3]}; was it written by analyze?")
        return read_columns(self.path, names)


@dataclass(frozen=True)
class HeldRun:
    """A :class:`Run` already in memory (a replay just run, a test's), as :class:`RunColumns`."""

    run: Run

    @property
    def name(self) -> str:
        return self.run.name

    @property
    def n_joints(self) -> int:
        return self.run.n_joints

    @property
    def n_links(self) -> int:
        return int(self.run.link_p_m.shape[1])

    @property
    def t_ns(self) -> NDArray[np.int64]:
        return self.run.t_ns

    @cached_property
    def _table(self) -> pd.DataFrame:
        return run_table(self.run)

    def has(self, names: Sequence[str]) -> bool:
        return all(c in self._table.columns for c in names)

    def block(self, names: Sequence[str]) -> F64:
        out: F64 = self._table[list(names)].to_numpy(np.float64)
        return out


@dataclass(frozen=True)
class RecordingInputs:
    """One trial's material for a recording.

    Attributes
    ----------
    trial_id : the trial's name (the recording's name).
    hw_runs : head source -> hardware run (``mocap``, ``estimate``), joint-state clock, ns,
        read by columns as they are drawn.
    headline : the source whose head pose poses the drawn hardware robot.
    hw_contacts : per-link contact table (``t_ns`` int64, ``contact_NN`` bool) or None.
    twin : the twin's run on the log's clock, or None.
    twin_contacts : the twin's per-link contact table (same columns), or None.
    images : the log's stereo image index (left frames decoded on demand), or None.
    notes : what was left out and why (no log, no twin, ...).
    """

    trial_id: str
    hw_runs: Mapping[str, RunColumns]
    headline: str
    hw_contacts: pd.DataFrame | None = None
    twin: RunColumns | None = None
    twin_contacts: pd.DataFrame | None = None
    images: ImageIndex | None = None
    notes: tuple[str, ...] = field(default=())
    verdict: str = ""  # the analysis's verdict on the headline figures: "ok" or "DEGRADED: reasons"

    @property
    def hw(self) -> RunColumns:
        """The headline hardware run."""
        return self.hw_runs[self.headline]


def _metrics(folder: Path) -> dict[str, Any]:
    path = folder / "metrics.json"
    try:
        doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ReportError(f"{path}: cannot read the result's metrics ({err}); give a folder written by "
                          f"'cobra-twin analyze'") from err
    return doc


def _read_run(folder: Path, source: str, header: Mapping[str, Any]) -> StoredRun:
    path = folder / f"run_{source}.parquet"
    if not path.is_file():
        raise ReportError(f"{path}: the {source} run metrics.json names is not in the folder; rerun analyze")
    try:
        int(header["n_joints"]), int(header["n_links"])
    except (KeyError, TypeError, ValueError) as err:
        raise ReportError(f"{folder / 'metrics.json'}: the {source} run's header lacks or mangles {err}; "
                          f"rerun analyze") from err
    return StoredRun(path, header)


def _contacts(folder: Path) -> pd.DataFrame | None:
    """The contact timeline's stamps and per-link states (the columns drawn; not its forces)."""
    import pyarrow.parquet as pq

    path = folder / "contact_timeline.parquet"
    if not path.exists():
        return None
    names = [str(c) for c in pq.read_schema(path).names]
    if "t_ns" not in names:
        return None
    drawn = [c for c in names if c == "t_ns" or c.startswith("contact_")]
    return pd.DataFrame(dict(zip(drawn, read_columns(path, drawn), strict=True)))


def _images(log: Path | None, topic_map: str | os.PathLike[str] | None, notes: list[str]) -> ImageIndex | None:
    if log is None:
        notes.append("no log given: the recording has no stereo image")
        return None
    try:
        trial = open_trial(log, topic_map)
    except CobraTwinError as err:
        notes.append(f"stereo images left out: the log {log} cannot be read ({err})")
        return None
    if trial.images is None:
        notes.append(f"the log {log} has no stereo images")
    return trial.images


def inputs_from_folder(folder: str | os.PathLike[str], log: str | os.PathLike[str] | None = None, *,
                       twin: Run | None = None, twin_contacts: pd.DataFrame | None = None,
                       topic_map: str | os.PathLike[str] | None = None, images: bool = True,
                       image_index: ImageIndex | None = None) -> RecordingInputs:
    """The recording's inputs from a result folder (see the module docstring).

    Parameters
    ----------
    folder : a result folder holding ``metrics.json`` with its ``runs`` section.
    log : the trial's log, for the stereo images; the ``source`` in ``metrics.json`` when None
        (left out, with a note, when it cannot be read).
    twin : the twin's run; ``run_twin.parquet`` of the folder when None and present.
    twin_contacts : the twin's contact table (``t_ns``, ``contact_NN``), when it has one.
    topic_map : the log's topic map (YAML), for a log whose image topics differ from the contract.
    images : False to leave the log unopened and the images out.
    image_index : the log's images already open (the analysis's own), so the log is not read again.

    Raises
    ------
    ReportError
        The folder has no metrics or no hardware run to draw.
    """
    root = Path(folder)
    doc = _metrics(root)
    headers: Mapping[str, Any] = doc.get("runs") or {}
    notes: list[str] = []
    hw = {src: _read_run(root, src, h) for src, h in headers.items() if src != TWIN_SOURCE}
    if not hw:
        raise ReportError(f"{root}: metrics.json names no hardware run ('runs' is {sorted(headers) or 'empty'}); "
                          f"re-run 'cobra-twin analyze' to write the runs")
    headline = str((doc.get("locomotion") or {}).get("pose_source") or next(iter(hw)))
    if headline not in hw:
        headline = next(iter(hw))
    twin_run: RunColumns | None = HeldRun(twin) if twin is not None else None
    if twin_run is None and TWIN_SOURCE in headers:
        twin_run = _read_run(root, TWIN_SOURCE, headers[TWIN_SOURCE])
    if twin_run is None:
        notes.append("no twin run in the results (run_twin.parquet): /sim is empty")
    source = log if log is not None else doc.get("source")
    index = image_index if image_index is not None or not images else \
        _images(Path(source) if source else None, topic_map, notes)
    return RecordingInputs(trial_id=str(doc.get("trial_id", root.name)), hw_runs=hw, headline=headline,
                           hw_contacts=_contacts(root), twin=twin_run, twin_contacts=twin_contacts,
                           images=index if images else None, notes=tuple(notes), verdict=_verdict(doc))


def _verdict(doc: Mapping[str, Any]) -> str:
    v = doc.get("verdict")
    if not isinstance(v, dict):
        return "verdict unknown (metrics.json has none)"
    if not v.get("degraded"):
        return "ok"
    return "DEGRADED: " + "; ".join(str(r) for r in v.get("reasons", ()))
