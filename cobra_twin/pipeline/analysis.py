"""Analyze one trial end to end, as a chain of typed stages.

ingest (Trial) -> estimation (head state) -> contacts -> the run model (``hardware_run``:
head pose + encoders -> centre of mass) -> locomotion (gait segmentation from the
commands, per-cycle advance, energy, cost of transport, duty) -> verdict (was any of it
computed from degraded input?).

The headline advance comes from motion capture where the lab had it, else from the robot's
own estimate, as the paper did on sand; where both exist both are measured, so the
estimate can be held against the lab. Nothing here reads ground truth: scoring is delegated
to the estimation package's evaluation and contact-scoring modules and to
:mod:`cobra_twin.pipeline.truth_scoring` and :mod:`cobra_twin.pipeline.truth_series`, the only
readers of ``/groundtruth/*``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import CobraTwinError, LocomotionError, MissingRoleError
from cobra_twin.estimation.contacts.detect import ContactEstimate
from cobra_twin.estimation.contacts.score import ContactScore, score_trial
from cobra_twin.estimation.contacts.stage import ContactConfig, infer_contacts
from cobra_twin.estimation.evaluate import Evaluation, evaluate, resolve_reference
from cobra_twin.estimation.pipeline import EstimateConfig, EstimateResult, estimate_trial
from cobra_twin.estimation.trajectory import Trajectory
from cobra_twin.ingest import Trial, open_trial
from cobra_twin.ingest.calibration import RigCalibration
from cobra_twin.locomotion import (
    Locomotion,
    Run,
    SegmentOptions,
    TerrainComparison,
    TrialCycles,
    compare_terrains,
    measure,
)
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import COBRA, CobraSpec
from cobra_twin.pipeline.hardware import hardware_run
from cobra_twin.pipeline.memory import release_freed
from cobra_twin.pipeline.progress import StageProgress, reporting_to
from cobra_twin.pipeline.released import contacts_past_scoring, estimate_past_contacts, estimate_past_estimate
from cobra_twin.pipeline.replay_stage import ReplayOutcome, replay_stage
from cobra_twin.pipeline.truth_series import (
    TRUTH_THE_ANALYSIS_SETS_ASIDE,
    TRUTH_THE_ANALYSIS_SKIPS,
    contact_truth_table,
)
from cobra_twin.pipeline.verdict import Verdict, assess

BoolArray = NDArray[np.bool_]
#: the truth role the contacts are scored against (after the contacts stage)
CONTACT_TRUTH_ROLE = "groundtruth_contacts"
#: the roles the replay stage reads of the trial (the last stage to read its tables)
REPLAY_ROLES = ("joint_commands",)
#: the roles read after the estimate next by the locomotion (the run model: commands, motion
#: capture's head, the pack voltage) and the replay, not by the contacts: set aside on disk over
#: the contacts stage (:meth:`Trial.set_aside`; read back, bit for bit, by their next reader)
PAST_CONTACTS_ROLES = ("joint_commands", "mocap", "battery")


@dataclass(frozen=True)
class AnalysisConfig:
    """What one trial's analysis fuses, detects, segments and scores against.

    ``reference``: ``auto`` (motion capture, else the simulated log's exact pose, for
    scoring only), ``mocap``, ``none``, or a path to a TUM file. ``segment``: gait
    segmentation overrides (all detected from the commands by default).
    ``max_unaided_s``: a stretch of the measured cycles longer than this without an aiding
    measurement (VO) marks an estimate-based figure degraded.
    """

    sensors: tuple[str, ...] = ("imu", "vo")
    contact_method: str = "observer"
    reference: str = "auto"
    segment: SegmentOptions = field(default_factory=SegmentOptions)
    contact_skip_s: float = 1.0  # left out of the contact scores (settling)
    max_unaided_s: float = 0.5
    calibration: RigCalibration | None = None  # a calibration file's values, over what the log implies
    replay_profile: str = "nominal"  # the twin profile (name or YAML file) the replay stage runs with
    replay_skip: str = ""  # a non-empty reason skips the replay stage (stated in metrics.json)


@dataclass(frozen=True)
class TrialAnalysis:
    """Everything one trial's analysis produced (see :func:`analyze_trial`).

    ``locomotion`` is the headline (from ``pose_source``); ``by_source`` holds every head
    source measured (``mocap``, ``estimate``), each on its own :class:`Run` and with its own
    verdict in ``verdicts`` (the estimate beside a mocap headline can be degraded alone).
    """

    source: str
    metadata: Mapping[str, str]
    estimate: EstimateResult
    evaluation: Evaluation | None
    contacts: ContactEstimate
    contact_score: ContactScore | None
    pose_source: str
    runs: Mapping[str, Run]
    by_source: Mapping[str, Locomotion]
    verdicts: Mapping[str, Verdict]
    validation: Mapping[str, Any]
    notes: tuple[str, ...] = ()
    replay: ReplayOutcome | None = None
    # scoring only (simulated logs, mocap): the reference the estimate was scored against and
    # the contact truth at the detector's stamps, kept for the report's error and gait plots
    # (the reference None where a mocap run stands for it: the error series read that run)
    reference: Trajectory | None = None
    contact_truth: pd.DataFrame | None = None

    @property
    def trial_id(self) -> str:
        return self.metadata.get("trial_id", Path(self.source).stem)

    @property
    def terrain(self) -> str:
        return self.metadata.get("terrain", "unknown")

    @property
    def gait(self) -> str:
        return self.metadata.get("gait", "unknown")

    @property
    def verdict(self) -> Verdict:
        """The verdict on the headline figures."""
        return self.verdicts[self.pose_source]

    @property
    def locomotion(self) -> Locomotion | None:
        return self.by_source.get(self.pose_source)

    @property
    def run(self) -> Run | None:
        return self.runs.get(self.pose_source)

    @property
    def head(self) -> Trajectory:
        """The head path the headline figures come from."""
        run = self.run
        if run is None:
            return self.estimate.head
        return Trajectory(run.t_ns.astype(np.float64) * 1e-9, run.head_p_m, run.head_quat_xyzw, self.pose_source)

    @property
    def displacement_per_cycle_m(self) -> float | None:
        loc = self.locomotion
        return None if loc is None else loc.summary.advance_per_cycle_m

    @property
    def freq_hz(self) -> float | None:
        loc = self.locomotion
        return None if loc is None else loc.segmentation.freq_hz


def analyze_trial(path: str | os.PathLike[str], config: AnalysisConfig | None = None, *,
                  topic_map: str | os.PathLike[str] | None = None,
                  cache_dir: str | os.PathLike[str] | None = None,
                  progress: StageProgress | None = None, spec: CobraSpec = COBRA) -> TrialAnalysis:
    """Analyze one trial log (any format ingest reads); ``progress`` as :func:`analyze` takes it.

    Raises
    ------
    MissingRoleError
        The log lacks IMU or joint states (or images when ``vo`` is among the sensors).
    EstimationError, ContactError, ConfigError
        A stage cannot run on this log; the message says which and why.
    """
    cfg = config or AnalysisConfig()
    trial = open_for_analysis(path, cfg, topic_map=topic_map, cache_dir=cache_dir, progress=progress)
    try:
        return analyze(trial, cfg, progress=progress, spec=spec, cache_dir=cache_dir)
    finally:
        if trial.images is not None:
            trial.images.close()


def open_for_analysis(path: str | os.PathLike[str], cfg: AnalysisConfig, *,
                      topic_map: str | os.PathLike[str] | None = None,
                      cache_dir: str | os.PathLike[str] | None = None,
                      progress: StageProgress | None = None) -> Trial:
    """The trial opened with the roles ``cfg``'s sensors need (the caller closes its images),
    without the tables no stage reads (never decoded into tables: see ``open_trial``'s ``skip``),
    the truth read late set aside as it is read (``open_trial``'s ``aside``)."""
    require = ["imu", "joint_states"] + (["left_image", "right_image"] if "vo" in cfg.sensors else [])
    trial = open_trial(path, topic_map, require=tuple(require), cache_dir=cache_dir,
                       progress=progress, skip=TRUTH_THE_ANALYSIS_SKIPS, aside=TRUTH_THE_ANALYSIS_SETS_ASIDE)
    release_freed()  # the decoder's blocks: freed, but held by the allocator (see pipeline.memory)
    return trial


def _freq_hint(metadata: Mapping[str, str]) -> float | None:
    try:
        f = float(metadata.get("freq_hz", "nan"))
    except ValueError:
        return None
    return f if np.isfinite(f) and f > 0 else None


def head_sources(trial: Trial, est: EstimateResult) -> dict[str, Trajectory]:
    """The head tracks the log offers: motion capture where present, and the estimate."""
    out: dict[str, Trajectory] = {}
    try:
        table = trial.samples("mocap")
        if len(table) >= 2:
            out["mocap"] = Trajectory.from_table(table, name="mocap")
    except MissingRoleError:
        pass
    out["estimate"] = est.head
    return out


def _contacts_on(run: Run, contacts: ContactEstimate) -> BoolArray:
    """The contact states at the run's samples (both count seconds from the first joint stamp)."""
    idx = np.clip(np.searchsorted(contacts.t_s, run.t_s), 0, contacts.t_s.size - 1)
    state: BoolArray = contacts.state[idx]
    return state


#: the fields of a :class:`Run` that come from the joint states alone, not from its head track
_JOINT_FIELDS = ("t_ns", "q_rad", "dq_radps", "qcmd_rad", "tau_nm", "i_a", "v_pack_v")


def _sharing_joints(run: Run, others: Iterable[Run]) -> Run:
    """``run`` holding views of the joint arrays of an earlier run where it has a stretch of that
    run's joint samples and the values are equal (the head sources' runs differ in their head
    and in how far their head tracks reach, not in their joints: one copy is kept, made
    read-only, so that no stage can change one run's through the other's)."""
    n = len(run.t_ns)
    for other in others:
        k = int(np.searchsorted(other.t_ns, run.t_ns[0]))
        if not np.array_equal(run.t_ns, other.t_ns[k : k + n]):
            continue
        same = {}
        for name in _JOINT_FIELDS:
            mine, theirs = getattr(run, name), getattr(other, name)
            if mine is not None and theirs is not None and np.array_equal(mine, theirs[k : k + n]):
                theirs.setflags(write=False)
                same[name] = theirs[k : k + n]
        return replace(run, **same)
    return run


def _locomotion(trial: Trial, heads: Mapping[str, Trajectory], contacts: ContactEstimate, cfg: AnalysisConfig,
                spec: CobraSpec, failures: dict[str, str]) -> tuple[dict[str, Run], dict[str, Locomotion]]:
    """Runs and locomotion figures per head source; ``failures`` gets why a source has none."""
    runs: dict[str, Run] = {}
    locs: dict[str, Locomotion] = {}
    servo = ServoModel()
    for source, head in heads.items():
        try:
            run = _sharing_joints(hardware_run(trial, head, source, spec), runs.values())
            runs[source] = run
            locs[source] = measure(run, cfg.segment, servo, _contacts_on(run, contacts))
        except LocomotionError as err:
            failures[source] = str(err)
    return runs, locs


def analyze(trial: Trial, cfg: AnalysisConfig, *, progress: StageProgress | None = None,
            spec: CobraSpec = COBRA, cache_dir: str | os.PathLike[str] | None = None) -> TrialAnalysis:
    """The stages on an opened trial (see the module docstring); ``progress`` is told of each
    stage from "estimate" to "replay" (:data:`cobra_twin.pipeline.progress.ANALYSIS_STAGES`).
    ``cache_dir``: the ingest cache's folder, where the trial's VO is also kept across analyses.

    The trial is the analysis's: each of its tables is let go (:meth:`Trial.let_go`) once its
    last reader is done with it (the truth but the contacts' once the reference is resolved,
    before the estimate; the contact truth after the contacts, set aside on disk until their
    scoring (:meth:`Trial.set_aside`); the commands, motion capture and the battery, read next
    by the locomotion, set aside over the contacts; every table but the commands before the
    replay, the commands once the replay has read them), and the caller's trial has them no more."""
    notes: list[str] = []
    metadata = dict(trial.metadata)
    progress = reporting_to(progress)
    progress.stage("estimate", len(trial.images) if "vo" in cfg.sensors and trial.images is not None else None)
    ref = resolve_reference(trial, cfg.reference)
    # the reference is the last reader of every truth but the contacts': those tables (the 1 kHz
    # head-pose truth, 0.07 MB per log second) leave the trial before the estimate, not after the contacts
    trial.let_go(tuple(r for r in trial.truth_roles if r != CONTACT_TRUTH_ROLE))
    # the contact truth's one reader is the contact scoring, after the estimate and the contacts:
    # set aside in a temporary file until then (the 1 kHz states and forces, 0.12 MB per log
    # second, sat under both stages' peaks); the scoring reads only its columns from that file,
    # straight into the truth's arrays (Trial.stacked), the table itself staying aside until let go
    trial.set_aside((CONTACT_TRUTH_ROLE,))
    est = estimate_trial(trial, EstimateConfig(sensors=cfg.sensors, calibration=cfg.calibration), progress=progress,
                         cache_dir=cache_dir)
    hint = cfg.segment.freq_hz or _freq_hint(metadata)
    evaluation = None
    if ref is not None:
        evaluation = evaluate(est.head, ref, max_diff_s=0.01, align="se3", clock_offset_s="auto",
                              gait_cycle_s=1.0 / hint if hint else None)
    est = estimate_past_estimate(est)  # the filter's position, accel bias, 1-sigma: read by none past here
    # the commands and motion capture (6.2 MB over a 300 s trial) sat under the contacts' peak
    trial.set_aside(PAST_CONTACTS_ROLES)
    release_freed()  # VO's frames and the filter's and the smoother's per-step temporaries
    # the contact detector is fed the estimator's attitude and rates: one head filter per analysis
    progress.stage("contacts")
    contacts = infer_contacts(trial, ContactConfig(cfg.contact_method), spec, 1.0 / hint if hint else None, est)
    score = score_trial(trial, contacts, t_from_s=cfg.contact_skip_s)
    contact_truth = _contact_truth(trial, contacts) if score is not None else None
    # the filter's per-state arrays and the fit's world forces, gaps and misfit: read by the
    # contacts stage alone, held to the end of the analysis otherwise (see pipeline.released)
    est, contacts = estimate_past_contacts(est), contacts_past_scoring(contacts)
    # the truth is scored (the reference above, the contacts here): no later stage reads it, so
    # its tables (the 1 kHz contact and pose truth) leave the trial before the locomotion and the
    # replay, not after
    trial.let_go(trial.truth_roles)
    release_freed()  # the contact fit's per-sample temporaries, and the truth
    progress.stage("locomotion")
    heads = head_sources(trial, est)
    failures: dict[str, str] = {}
    runs, locs = _locomotion(trial, heads, contacts, cfg, spec, failures)
    notes += [f"locomotion from {k}: {v}" for k, v in failures.items()]
    pose_source = "mocap" if "mocap" in heads else "estimate"
    if "battery" not in trial.roles:
        notes.append("no battery_state: standby power at the nominal pack voltage")
    verdicts = {src: assess(trial, est, src, locs.get(src), cfg.max_unaided_s, cfg.sensors, failures.get(src, ""))
                for src in heads}
    del heads  # motion capture's head track (the runs hold theirs at the joint stamps): not past here
    if "mocap" in runs:  # the error series' reference is then the mocap run (pipeline.series), not ``ref``
        ref = None  # (the reference's own track, 0.008 MB per log second, held to the end otherwise)
    # the replay reads only the commands: the other tables (the IMU, the joint states, motion
    # capture, 0.07 MB per log second) leave the trial before it, not after the analysis
    _keep_only(trial, REPLAY_ROLES)
    release_freed()  # the kinematics' and the cycle measures' temporaries, and those tables
    head_run, head_loc = runs.get(pose_source), locs.get(pose_source)
    progress.stage("replay")
    replay = replay_stage(trial, head_run, head_loc.segmentation if head_loc is not None else None,
                          _contacts_on(head_run, contacts) if head_run is not None else None,
                          profile=cfg.replay_profile, skip=cfg.replay_skip, spec=spec, last_reader=True)
    release_freed()  # the twin's per-step buffers
    return TrialAnalysis(source=str(trial.source), metadata=metadata, estimate=est, evaluation=evaluation,
                         contacts=contacts, contact_score=score, pose_source=pose_source, runs=runs,
                         by_source=locs, verdicts=verdicts, validation=trial.report.to_dict(),
                         notes=tuple(notes) + tuple(est.notes), replay=replay,
                         reference=ref if evaluation is not None else None, contact_truth=contact_truth)


def _keep_only(trial: Trial, roles: tuple[str, ...]) -> None:
    """Let go of the tables of every role of ``trial`` but ``roles`` (and of any topic they share)."""
    kept = {trial.roles.get(r) for r in roles}
    trial.let_go(tuple(r for r, topic in trial.roles.items() if topic not in kept))


def _contact_truth(trial: Trial, contacts: ContactEstimate) -> pd.DataFrame | None:
    """The contact truth for the report's gait diagram (scoring only; None where unreadable)."""
    try:
        return contact_truth_table(contacts, trial)
    except CobraTwinError:
        return None


def trial_cycles(a: TrialAnalysis) -> TrialCycles | None:
    """The headline cycles of an analysed trial, for the sand-against-rigid comparison."""
    loc = a.locomotion
    if loc is None:
        return None
    c = loc.cycles
    return TrialCycles(a.trial_id, a.gait, a.terrain, _freq_hint(a.metadata) or loc.segmentation.freq_hz,
                       c["com_advance_m"].to_numpy(np.float64), c["elec_energy_j"].to_numpy(np.float64),
                       c["mech_energy_j"].to_numpy(np.float64), loc.summary.mass_kg, a.verdict.degraded)


def terrain_comparisons(analyses: list[TrialAnalysis], *, seed: int = 0) -> list[TerrainComparison]:
    """Sand against rigid ground for every gait and frequency among ``analyses``."""
    cycles = [c for a in analyses if (c := trial_cycles(a)) is not None]
    return compare_terrains(cycles, seed=seed)
