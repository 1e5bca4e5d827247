"""Analyze one trial end to end: ingest -> head trajectory (EKF + VO) -> contact events ->
locomotion figures measured from the log itself, scored where the log has a reference.

The locomotion figures are what the platform reports about efficiency: advance per gait
cycle (from motion capture where the lab had it, else from the robot's own estimate, as
the paper did on sand) and electrical power from the servo currents and pack voltage.
Nothing here reads ground truth: scoring is delegated to the estimation package's
evaluation and contact-scoring modules, which are the only readers of ``/groundtruth/*``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import ConfigError, EstimationError, MissingRoleError
from cobra_twin.estimation.contacts.detect import ContactEstimate, ground_kind, make_detector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.inputs import motion_from_trial
from cobra_twin.estimation.contacts.score import ContactScore, score_trial
from cobra_twin.estimation.evaluate import Evaluation, evaluate, resolve_reference
from cobra_twin.estimation.pipeline import EstimateConfig, EstimateResult, estimate_trial
from cobra_twin.estimation.trajectory import Trajectory, write_tum
from cobra_twin.ingest import Trial, open_trial
from cobra_twin.jsonio import to_jsonable
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import COBRA, CobraSpec

F64 = NDArray[np.float64]

@dataclass(frozen=True)
class AnalysisConfig:
    """What one trial's analysis fuses, detects and scores against.

    ``reference``: ``auto`` (motion capture, else the simulated log's exact pose, for
    scoring only), ``mocap``, ``none``, or a path to a TUM file.
    """

    sensors: tuple[str, ...] = ("imu", "vo")
    contact_method: str = "observer"
    reference: str = "auto"
    settle_s: float = 4.0  # left out of the locomotion figures: the gaits ramp up over 2 s
    contact_skip_s: float = 1.0  # left out of the contact scores (settling)

@dataclass(frozen=True)
class Locomotion:
    """How far and how efficiently the robot moved, measured from the log.

    ``source`` names the trajectory the advance comes from (``mocap`` or ``estimate``);
    ``n_cycles`` whole gait cycles after ``settle_s`` are used; power is the servo model's
    electrical input (winding loss + back-EMF work + standby) from the logged currents.
    """

    source: str
    freq_hz: float | None
    n_cycles: int
    window_s: float
    speed_mps: float
    displacement_per_cycle_m: float | None
    mean_elec_power_w: float
    cot_elec_j_per_kg_m: float

@dataclass(frozen=True)
class TrialAnalysis:
    """Everything one trial's analysis produced (see :func:`analyze_trial`)."""

    source: str
    metadata: dict[str, str]
    estimate: EstimateResult
    evaluation: Evaluation | None
    contacts: ContactEstimate
    contact_score: ContactScore | None
    locomotion: Locomotion
    head: Trajectory  # the head path the locomotion figures come from (locomotion.source)
    notes: tuple[str, ...] = field(default=())

    @property
    def trial_id(self) -> str:
        return self.metadata.get("trial_id", Path(self.source).stem)

    @property
    def terrain(self) -> str:
        return self.metadata.get("terrain", "unknown")

    @property
    def displacement_per_cycle_m(self) -> float | None:
        return self.locomotion.displacement_per_cycle_m

    def metrics(self) -> dict[str, Any]:
        """JSON-ready figures of this trial (what ``metrics.json`` holds)."""
        out: dict[str, Any] = {
            "trial_id": self.trial_id,
            "source": self.source,
            "terrain": self.metadata.get("terrain"),
            "gait": self.metadata.get("gait"),
            "freq_hz": self.locomotion.freq_hz,
            "locomotion": asdict(self.locomotion),
            "estimate": {"sensors": list(self.estimate.sensors), "n_poses": len(self.estimate.head),
                         "path_length_m": self.estimate.head.path_length_m},
            "contacts": {"method": self.contacts.method, "duty_factor": self.contacts.duty_factor,
                         "n_events": int(len(self.contacts.events)),
                         "duty_per_link": dict(zip(self.contacts.link_names,
                                                   map(float, self.contacts.duty_per_link), strict=True))},
            "notes": list(self.notes),
        }
        if self.evaluation is not None:
            ev = self.evaluation.to_dict()
            ev.pop("T_ref_est", None)
            out["estimate"]["evaluation"] = ev
        if self.contact_score is not None:
            out["contacts"]["score"] = self.contact_score.to_dict()
        return out

def _freq_hz(metadata: dict[str, str]) -> float | None:
    try:
        f = float(metadata.get("freq_hz", "nan"))
    except ValueError:
        return None
    return f if np.isfinite(f) and f > 0 else None

def _window(t_s: F64, t_from_s: float, period_s: float | None) -> tuple[float, float, int]:
    """Start, end and number of whole cycles of the analysis window (all of it if no period)."""
    t0, t1 = max(float(t_s[0]) + t_from_s, float(t_s[0])), float(t_s[-1])
    if t1 <= t0:
        raise EstimationError(f"trial is {t1 - float(t_s[0]):.1f} s long; the locomotion figures "
                              f"leave out the first {t_from_s:.1f} s (settle_s)")
    if period_s is None:
        return t0, t1, 0
    n = int((t1 - t0) // period_s)
    if n < 1:
        raise EstimationError(f"trial leaves {t1 - t0:.1f} s after settling, less than one gait cycle "
                              f"({period_s:.1f} s); lower settle_s or record longer")
    return t0, t0 + n * period_s, n

def _horizontal_position(traj: Trajectory, t: float) -> F64:
    return np.array([np.interp(t, traj.t_s, traj.p_xyz_m[:, k]) for k in (0, 1)])

def electrical_power_w(trial: Trial, servo: ServoModel) -> tuple[F64, F64]:
    """Total electrical input of the servos over time, from logged current and pack voltage.

    Per joint ``max(i (R i + ke dq), 0)`` (winding loss plus back-EMF work, no regeneration
    credited, as :meth:`ServoModel.electrical_power_w`) plus each servo's standby draw.
    Returns ``(t_s, p_w)``, ``t_s`` in seconds since the first joint_states stamp.
    """
    joints = trial.table("joint_states")
    i_cols = sorted(c for c in joints.columns if c.startswith("i_") and c.endswith("_a"))
    dq_cols = [c.replace("i_", "dq_", 1).replace("_a", "_radps") for c in i_cols]
    if not i_cols or any(c not in joints.columns for c in dq_cols):
        raise MissingRoleError(f"{trial.source}: joint_states carry no servo currents/velocities "
                               f"(columns i_XX_a, dq_XX_radps); cannot compute electrical power")
    t_ns = joints["t_ns"].to_numpy(np.int64)
    t_s = (t_ns - t_ns[0]) * 1e-9
    try:
        bat = trial.table("battery")
        v = np.interp(t_ns.astype(np.float64), bat["t_ns"].to_numpy(np.float64), bat["voltage_v"].to_numpy())
    except MissingRoleError:
        v = np.full(len(t_ns), 14.8)  # nominal 4S pack (contract); the caller notes it
    i = joints[i_cols].to_numpy(np.float64)
    dq = joints[dq_cols].to_numpy(np.float64)
    p = np.maximum(servo.applied_voltage_v(i, dq) * i, 0.0) + servo.standby_power_w(v[:, None])
    return t_s, p.sum(axis=1)


def locomotion(trial: Trial, head: Trajectory, source: str, settle_s: float,
               spec: CobraSpec = COBRA, servo: ServoModel | None = None) -> Locomotion:
    """Advance per cycle, speed and electrical cost of transport over whole gait cycles."""
    freq = _freq_hz(dict(trial.metadata))
    period = 1.0 / freq if freq else None
    t0, t1, n = _window(head.t_s, settle_s, period)
    d_xy = float(np.linalg.norm(_horizontal_position(head, t1) - _horizontal_position(head, t0)))
    speed = d_xy / (t1 - t0)
    t_p, p_w = electrical_power_w(trial, servo or ServoModel())
    # the head trajectory and joint tables share the log clock; align both on seconds since start
    t_head0 = float(head.t_s[0])
    sel = (t_p >= t0 - t_head0) & (t_p <= t1 - t_head0)
    mean_p = float(p_w[sel].mean()) if sel.any() else float(p_w.mean())
    cot = mean_p / (spec.total_mass_kg * speed) if speed > 0 else float("inf")
    return Locomotion(source=source, freq_hz=freq, n_cycles=n, window_s=t1 - t0, speed_mps=speed,
                      displacement_per_cycle_m=(d_xy / n) if n else None,
                      mean_elec_power_w=mean_p, cot_elec_j_per_kg_m=cot)

def _contacts(trial: Trial, method: str, period_s: float | None, spec: CobraSpec) -> ContactEstimate:
    motion = motion_from_trial(trial, spec.n_joints)
    params = {} if method == "threshold" else {"ground": ground_kind(trial.metadata)}
    return make_detector(method, ChainModel.from_spec(spec), **params).detect(motion, period_s)

def analyze_trial(path: str | os.PathLike[str], config: AnalysisConfig | None = None, *,
                  topic_map: str | os.PathLike[str] | None = None,
                  cache_dir: str | os.PathLike[str] | None = None,
                  progress: Any = None, spec: CobraSpec = COBRA) -> TrialAnalysis:
    """Analyze one trial log (any format ingest reads).

    Raises
    ------
    MissingRoleError
        The log lacks IMU or joint states (or images when ``vo`` is among the sensors).
    EstimationError, ContactError, ConfigError
        A stage cannot run on this log; the message says which and why.
    """
    cfg = config or AnalysisConfig()
    require = ["imu", "joint_states"] + (["left_image", "right_image"] if "vo" in cfg.sensors else [])
    trial = open_trial(path, topic_map, require=tuple(require), cache_dir=cache_dir)
    try:
        return _analyze(trial, cfg, progress, spec)
    finally:
        if trial.images is not None:
            trial.images.close()

def _analyze(trial: Trial, cfg: AnalysisConfig, progress: Any, spec: CobraSpec) -> TrialAnalysis:
    notes: list[str] = []
    metadata = dict(trial.metadata)
    est = estimate_trial(trial, EstimateConfig(sensors=cfg.sensors), progress=progress)
    ref = resolve_reference(trial, cfg.reference)
    evaluation = None
    if ref is not None:
        freq = _freq_hz(metadata)
        evaluation = evaluate(est.head, ref, max_diff_s=0.01, align="se3", clock_offset_s="auto",
                              gait_cycle_s=1.0 / freq if freq else None)
    mocap = _mocap(trial)
    head, source = (mocap, "mocap") if mocap is not None else (est.head, "estimate")
    if "battery" not in trial.roles:
        notes.append("no battery_state: electrical power at the nominal 14.8 V pack voltage")
    loco = locomotion(trial, head, source, cfg.settle_s, spec)
    freq = _freq_hz(metadata)
    contacts = _contacts(trial, cfg.contact_method, 1.0 / freq if freq else None, spec)
    score = score_trial(trial, contacts, t_from_s=cfg.contact_skip_s)
    return TrialAnalysis(source=str(trial.source), metadata=metadata, estimate=est, evaluation=evaluation,
                         contacts=contacts, contact_score=score, locomotion=loco,
                         head=head, notes=tuple(notes) + tuple(est.notes))

def _mocap(trial: Trial) -> Trajectory | None:
    try:
        table = trial.table("mocap")
    except MissingRoleError:
        return None
    table = table.sort_values("t_ns").drop_duplicates("t_ns")
    return Trajectory.from_table(table, name="mocap")

def write_analysis(analysis: TrialAnalysis, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write a trial's results as data: metrics.json, the TUM trajectory, contact tables."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        paths = {"metrics": out / "metrics.json", "trajectory": out / "trajectory_tum.txt",
                 "events": out / "contact_events.parquet", "timeline": out / "contact_timeline.parquet"}
        paths["metrics"].write_text(json.dumps(analysis.metrics(), indent=2, default=to_jsonable),
                                    encoding="utf-8")
        write_tum(paths["trajectory"], analysis.estimate.head)
        analysis.contacts.events.to_parquet(paths["events"], index=False)
        analysis.contacts.timeline().to_parquet(paths["timeline"], index=False)
    except OSError as err:
        raise ConfigError(f"cannot write the analysis into {out}: {err}") from err
    return paths

@dataclass(frozen=True)
class TerrainLoss:
    """Advance per cycle of one gait and frequency on rigid ground and on sand."""

    gait: str
    freq_hz: float
    rigid_m: float
    sand_m: float

    @property
    def loss_fraction(self) -> float:
        """1 - sand / rigid: the share of the rigid-ground advance lost on sand."""
        return 1.0 - self.sand_m / self.rigid_m

def terrain_losses(analyses: Sequence[TrialAnalysis]) -> list[TerrainLoss]:
    """Pair rigid and sand trials of the same gait and frequency (repeats averaged)."""
    rows = [{"gait": a.metadata.get("gait"), "terrain": a.metadata.get("terrain"), "freq_hz": a.locomotion.freq_hz,
             "d": a.locomotion.displacement_per_cycle_m} for a in analyses]
    df = pd.DataFrame(rows).dropna()
    out: list[TerrainLoss] = []
    for (gait, freq), g in df.groupby(["gait", "freq_hz"]):
        by = g.groupby("terrain")["d"].mean()
        if "rigid" in by and "sand" in by and by["rigid"] > 0:
            # groupby keys are typed Hashable; the freq_hz column holds floats
            out.append(TerrainLoss(str(gait), float(cast(float, freq)), float(by["rigid"]), float(by["sand"])))
    return out

