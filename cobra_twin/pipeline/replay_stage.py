"""The replay stage: the trial's own commands through the twin, and the gap to the hardware.

Inside ``analyze`` (:func:`replay_stage`) it takes the headline hardware run, its
segmentation and the inferred contacts; on its own (:func:`replay_log`, the ``replay`` verb,
and calibration's :func:`replay_cases`) it gathers them from the log with the lighter path:
motion capture for the head where the log has it, else the IMU + stereo estimate. The
stage's result (:class:`ReplayOutcome`) is the twin's run (``run_twin.parquet``), the
per-cycle gap (``replay_cycles.parquet``) and the ``replay`` section of ``metrics.json``.
Nothing here reads ``/groundtruth/*``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import CobraTwinError, MissingRoleError, ReplayError
from cobra_twin.estimation.contacts.stage import ContactConfig, infer_contacts
from cobra_twin.estimation.pipeline import EstimateConfig, estimate_trial
from cobra_twin.estimation.trajectory import Trajectory
from cobra_twin.ingest import Trial, open_trial
from cobra_twin.locomotion import Run, Segmentation
from cobra_twin.locomotion.run_table import run_header
from cobra_twin.model.spec import COBRA, CobraSpec
from cobra_twin.pipeline.hardware import hardware_run
from cobra_twin.pipeline.memory import release_freed
from cobra_twin.pipeline.results import ResultWriter

if TYPE_CHECKING:  # the replay package imports PyBullet: loaded when a replay runs
    from cobra_twin.replay.profile import TwinProfile
    from cobra_twin.replay.session import ReplayCase, ReplayResult


@dataclass(frozen=True)
class ReplayOutcome:
    """What the replay stage did: ``result`` when it ran, else ``status`` and ``reason`` say why not."""

    status: str  # "done", "skipped" or "failed"
    reason: str = ""
    result: ReplayResult | None = None
    pose_source: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The ``replay`` section of ``metrics.json``."""
        body: dict[str, Any] = {"status": self.status, "reason": self.reason, "pose_source": self.pose_source}
        if self.result is not None:
            body.update(self.result.to_dict())
        return body


def _terrain(metadata: Mapping[str, str], override: str | None = None) -> str:
    terrain = override or metadata.get("terrain", "")
    if terrain not in ("rigid", "sand"):
        raise ReplayError(f"the trial's metadata names terrain {terrain!r}; replay knows 'rigid' and 'sand' "
                          f"(give the terrain with --terrain)")
    return terrain


def replay_stage(trial: Trial, run: Run | None, segmentation: Segmentation | None,
                 hw_contacts: NDArray[np.bool_] | None, *, profile: str = "nominal", skip: str = "",
                 spec: CobraSpec = COBRA, last_reader: bool = False) -> ReplayOutcome:
    """The replay stage of ``analyze`` on the headline run (never raises for a trial it cannot replay).

    Parameters
    ----------
    trial : the opened log (its commands and metadata).
    run, segmentation : the headline hardware run and its gait segmentation (None: no locomotion).
    hw_contacts : (N, L) inferred contact states on ``run``'s samples, or None.
    profile : twin profile name or file.
    skip : a non-empty reason skips the stage (said in the outcome).
    last_reader : the stage is the last reader of ``trial``'s commands (the analysis): it lets
        them go (:meth:`Trial.let_go`) once it has read them, before the twin runs (their table,
        13 columns at the command rate, 0.011 MB per log second, sat under the twin's peak).
    """
    if skip:
        return ReplayOutcome("skipped", skip)
    if run is None or segmentation is None:
        return ReplayOutcome("skipped", "no hardware run with whole steady cycles to replay against")
    try:
        from cobra_twin.replay.drive import CommandTrack
        from cobra_twin.replay.profile import load_profile
        from cobra_twin.replay.session import ReplayCase, drive_case, measure_gap

        case = ReplayCase(str(trial.metadata.get("trial_id", trial.source)), _terrain(trial.metadata), run,
                          CommandTrack.from_trial(trial, spec.n_joints), segmentation, hw_contacts)
        if last_reader:
            trial.let_go(("joint_commands",))
        twin_profile = load_profile(profile)
        # the analysis keeps the twin's run view and the gap: the twin records only its view and
        # contact states (its tables would sit in memory under the gap), and the view is what is kept
        twin = drive_case(case, twin_profile, spec, keep_sim=False)
        release_freed()  # the physics client's heap, freed at its disconnect, before the gap's temporaries
        result = measure_gap(case, twin, twin_profile, spec)
        return ReplayOutcome("done", "", replace(result, twin=result.twin.view_only()), run.pose_source)
    except CobraTwinError as err:
        return ReplayOutcome("failed", str(err), None, run.pose_source)


def _head(trial: Trial, spec: CobraSpec) -> tuple[Trajectory, str, Any]:
    """Motion capture where the log has it, else the IMU + stereo estimate (and that estimate)."""
    try:
        table = trial.samples("mocap")
        if len(table) >= 2:
            return Trajectory.from_table(table, name="mocap"), "mocap", None
    except MissingRoleError:
        pass
    est = estimate_trial(trial, EstimateConfig())
    return est.head, "estimate", est


def case_from_trial(trial: Trial, *, terrain: str | None = None, contacts: bool = True,
                    spec: CobraSpec = COBRA) -> tuple[ReplayCase, str, list[str]]:
    """A trial as a :class:`~cobra_twin.replay.session.ReplayCase`, its head source and notes.

    Raises
    ------
    ReplayError, MissingRoleError, LocomotionError, EstimationError
        No commands, no terrain, no head track, or no whole steady cycle.
    """
    from cobra_twin.replay.drive import CommandTrack
    from cobra_twin.replay.session import ReplayCase

    notes: list[str] = []
    head, source, est = _head(trial, spec)
    hw = hardware_run(trial, head, source, spec)
    case = ReplayCase.build(str(trial.metadata.get("trial_id", trial.source)), _terrain(trial.metadata, terrain),
                            hw, CommandTrack.from_trial(trial, spec.n_joints))
    if contacts:
        try:
            c = infer_contacts(trial, ContactConfig(), spec, case.segmentation.period_s, est)
            idx = np.clip(np.searchsorted(c.t_s, hw.t_s), 0, c.t_s.size - 1)
            case = ReplayCase(case.trial_id, case.terrain, hw, case.track, case.segmentation, c.state[idx])
        except CobraTwinError as err:
            notes.append(f"no contact comparison: {err}")
    return case, source, notes


def open_case(path: str | os.PathLike[str], *, terrain: str | None = None, contacts: bool = True,
              topic_map: str | os.PathLike[str] | None = None,
              spec: CobraSpec = COBRA) -> tuple[ReplayCase, str, list[str]]:
    """:func:`case_from_trial` of a log file or folder."""
    trial = open_trial(path, topic_map, require=("joint_states", "joint_commands"))
    try:
        return case_from_trial(trial, terrain=terrain, contacts=contacts, spec=spec)
    finally:
        if trial.images is not None:
            trial.images.close()


def replay_log(path: str | os.PathLike[str], profile: TwinProfile, *, terrain: str | None = None,
               topic_map: str | os.PathLike[str] | None = None, spec: CobraSpec = COBRA) -> tuple[ReplayOutcome, list[str]]:
    """Replay one log in the twin set up by ``profile`` (the ``replay`` verb).

    Raises
    ------
    CobraTwinError subclasses when the log cannot be read or replayed (the message says why).
    """
    from cobra_twin.replay.session import replay_case

    case, source, notes = open_case(path, terrain=terrain, topic_map=topic_map, spec=spec)
    return ReplayOutcome("done", "", replay_case(case, profile, spec, keep_sim=False), source), notes


def write_replay_tables(writer: ResultWriter, outcome: ReplayOutcome) -> None:
    """``run_twin.parquet`` and ``replay_cycles.parquet`` of a replay that ran (nothing otherwise)."""
    if outcome.result is None:
        return
    writer.run("twin", outcome.result.twin.run)
    from cobra_twin.replay.gap import written_cycles

    writer.table("replay_cycles", written_cycles(outcome.result.cycles))


def write_replay(outcome: ReplayOutcome, out_dir: str | os.PathLike[str], *, source: str,
                 notes: list[str]) -> Path:
    """The ``replay`` verb's result folder: ``metrics.json`` (``replay``, ``runs``, ``notes``) and the tables."""
    result = outcome.result
    if result is None:
        raise ReplayError(f"{source}: nothing to write, the replay {outcome.status}: {outcome.reason}")
    hw, twin = result.hw, result.twin.run
    out = Path(out_dir)
    with ResultWriter(out, verb="replay", trial_id=result.trial_id, source=source, t0_ns=int(hw.t0_ns)) as w:
        w.json("metrics", {"replay": outcome.to_dict(),
                           "runs": {outcome.pose_source: run_header(hw), "twin": run_header(twin)},
                           "notes": notes})
        w.run(outcome.pose_source, hw)
        write_replay_tables(w, outcome)
    return out
