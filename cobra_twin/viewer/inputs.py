"""What a recording is drawn from, read back from a saved result folder (and its log for images).

A result folder (``pipeline.results``) holds the hardware runs (``run_<source>.parquet``, their
scalars in ``metrics.json`` ``runs``), the inferred contacts (``contact_timeline.parquet``)
and, once a trial has been replayed, the twin's run (``run_twin.parquet``). The stereo
images are not copied into results: they are decoded from the log ``metrics.json`` names as
its ``source`` (or the one given), when that log can be read.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from cobra_twin.errors import CobraTwinError, ReportError
from cobra_twin.ingest import ImageIndex, open_trial
from cobra_twin.locomotion.run import Run
from cobra_twin.locomotion.run_table import run_from_table

TWIN_SOURCE = "twin"


@dataclass(frozen=True)
class RecordingInputs:
    """One trial's material for a recording.

    Attributes
    ----------
    trial_id : the trial's name (the recording's name).
    hw_runs : head source -> hardware run (``mocap``, ``estimate``), joint-state clock, ns.
    headline : the source whose head pose poses the drawn hardware robot.
    hw_contacts : per-link contact table (``t_ns`` int64, ``contact_NN`` bool) or None.
    twin : the twin's run on the log's clock, or None.
    twin_contacts : the twin's per-link contact table (same columns), or None.
    images : the log's stereo image index (left frames decoded on demand), or None.
    notes : what was left out and why (no log, no twin, ...).
    """

    trial_id: str
    hw_runs: Mapping[str, Run]
    headline: str
    hw_contacts: pd.DataFrame | None = None
    twin: Run | None = None
    twin_contacts: pd.DataFrame | None = None
    images: ImageIndex | None = None
    notes: tuple[str, ...] = field(default=())
    verdict: str = ""  # the analysis's verdict on the headline figures: "ok" or "DEGRADED: reasons"

    @property
    def hw(self) -> Run:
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


def _read_run(folder: Path, source: str, header: Mapping[str, Any]) -> Run:
    path = folder / f"run_{source}.parquet"
    try:
        table = pd.read_parquet(path)
    except (OSError, ValueError) as err:
        raise ReportError(f"{path}: cannot read the {source} run ({err})") from err
    return run_from_table(table, header)


def _contacts(folder: Path) -> pd.DataFrame | None:
    path = folder / "contact_timeline.parquet"
    if not path.exists():
        return None
    table = pd.read_parquet(path)
    return table if "t_ns" in table.columns else None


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
    if twin is None and TWIN_SOURCE in headers:
        twin = _read_run(root, TWIN_SOURCE, headers[TWIN_SOURCE])
    if twin is None:
        notes.append("no twin run in the results (run_twin.parquet): /sim is empty")
    source = log if log is not None else doc.get("source")
    index = image_index if image_index is not None or not images else \
        _images(Path(source) if source else None, topic_map, notes)
    return RecordingInputs(trial_id=str(doc.get("trial_id", root.name)), hw_runs=hw, headline=headline,
                           hw_contacts=_contacts(root), twin=twin, twin_contacts=twin_contacts,
                           images=index if images else None, notes=tuple(notes), verdict=_verdict(doc))


def _verdict(doc: Mapping[str, Any]) -> str:
    v = doc.get("verdict")
    if not isinstance(v, dict):
        return "verdict unknown (metrics.json has none)"
    if not v.get("degraded"):
        return "ok"
    return "DEGRADED: " + "; ".join(str(r) for r in v.get("reasons", ()))
