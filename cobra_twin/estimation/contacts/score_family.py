"""One member of the contact leave-out study on the family of stand-ins (issue 12): its log read
as the stage reads it, one detection, every figure of it, the grid of constants and the
objective they are chosen by; :mod:`score_study` runs the study over :mod:`score_folds`.

Reads contact truth (scoring only). Every member (:class:`FamilyLog`: a log of the family
of :mod:`cobra_twin.datasets.standin_family`, which the benchmark generates; estimation does
not import the log generators) is run from its own log as the stage runs it: the body model
from the log's robot description, the kind of ground from its metadata, the head's attitude,
rate and velocity from the detector's own filter on the IMU (``motion_source="imu"``), or from
the head estimator as ``analyze`` feeds it (``"estimate"``; on the family's logs, whose images
are black, that is its error-state filter on the IMU alone: dead reckoning, no VO). The residual
detector's gap-fusion constants (per kind of ground) are chosen by a grid search (:data:`GRID`,
:func:`grid`, objective :func:`objective`): fixed gap mid-points, and on sand mid-points as a
fraction of the trial's own stance depth (with ``rigid_calibration``, on rigid ground also as a
fraction of the loaded links' gap level, every member's fit then reading its joints' compliance
and that level, see ``compliance``); then, with them, the still start's hold
(:func:`hold_objective`) and with ``grid(blends=True)`` together with it the play operator's
hand-over (``still.play_operator_angles``; its own force fit per hold and hand-over); each
candidate is decided from one force fit per member and fit setting (:func:`force_fit`,
``ResidualDetector.decide``). A held-out member's figures (:func:`scores`)
are those of the observer and of the |torque| threshold baseline, at 1, 2 and 5 % of the
weight, the raw per-sample figures (the simulator's own contact flags) beside them, checked
against issue 12's targets (:func:`checks`). The speed (``rtf``: trial length over detection
CPU time) is the least of :data:`TIMING_REPEATS` runs.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation.contacts.detect import ContactEstimate, ForceFit, ResidualDetector, make_detector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.events import GAP_FUSION, GapFusion
from cobra_twin.estimation.contacts.inputs import joint_arrays, motion_from_trial
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.estimation.contacts.score import ContactTruth, score_estimate, truth_from_trial
from cobra_twin.estimation.contacts.score_folds import Grid
from cobra_twin.estimation.contacts.score_stance import WEIGHT_FRACTIONS, OnsetMisses, score_stance, still_start_liftoff
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.still import PLAY_BLEND_PERIODS, PLAY_FRACTION
from cobra_twin.estimation.contacts.stage import ContactConfig, body_model, detector_params, motion_of
from cobra_twin.estimation.pipeline import EstimateConfig, estimate_trial
from cobra_twin.ingest import open_trial
from cobra_twin.model.spec import COBRA

FloatArray = NDArray[np.float64]

#: the grid the fusion constants are chosen from: gap mid-point (m), scale (fraction of the
#: mid-point), switch cost
GRID: dict[str, tuple[float | None, ...]] = {"gap_mid_m": (0.002, 0.003, 0.004, 0.006, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06),
                                      "gap_scale": (0.3, 0.6), "switch_cost": (5.0, 10.0, 20.0),
                                      # the mid-point as a fraction of the trial's stance depth (sand)
                                      "depth_fraction": (0.6, 0.7, 0.8, 0.9, 1.0),
                                      # ... and of its gap level (rigid ground; see ``compliance``)
                                      "level_fraction": (0.5, 0.75, 1.0, 1.5, 2.0),
                                      "still_play_fraction": (0.0, 0.5, 1.0, 1.5),
                                      # the play operator's hand-over after the hold (gait periods;
                                      # None: the torque-sign model alone; see ``HAND_OVERS``)
                                      "still_play_blend_periods": (None, 0.25, 1.0 / 3.0, 0.5, 1.0),
                                      # the force term's mid-point at least this share of the weight
                                      # (None: noise-based alone), the gap's evidence for contact capped
                                      "force_weight_fraction": (None, 0.02), "gap_clip_on": (None, 1.0),
                                      # the gap's evidence weighed down where the gear play leaves
                                      # it uncertain (``play_gap``; False first: ties keep it off)
                                      "play_sigma": (False, True),
                                      # the contact constraint's gap scatter (m; ``play_fit``; None
                                      # first: the torque-sign model, ties keep it)
                                      "play_fit_gap_m": (None, 0.005, 0.01),
                                      # its guard: back to the first pass where the loaded links lie
                                      # further off one plane through the still start (m; ``play_fit``;
                                      # None last: see ``FIT_GUARDS``)
                                      "play_fit_guard": (0.012, 0.006, None),
                                      # on a round shell, only the lower link's point at a joint loaded
                                      # (m; ``junction``; None first: ties keep it off)
                                      "junction_margin_m": (None, 0.0005, 0.001, 0.002)}
#: why these hand-overs: None is the detector without the play operator (the torque-sign model
#: throughout, as before it); 1/4, 1/3 and 1/2 of a period are the values first compared on the
#: held-out figures (1/3 shipped), kept so the folds can confirm or move that choice on training
#: members alone; 1 period brackets them from above, towards the 1-2 s blends the family's true
#: link angles favour (``still.play_operator_angles``: 0.3-0.6 periods of gait 1, 0.5 of gait 2)
HAND_OVERS = GRID["still_play_blend_periods"]
#: why these scatters: 5 mm is how far the links the truth has in stance lie from their mean
#: height at the true link angles (4.5 mm on ``rigid_nominal``: the shell and contact model's own
#: scatter, a diagnosis against the truth, see ``play_fit``); 1 cm a softer constraint for grounds
#: that are less of a plane (ripples, sand)
PLAY_FITS = GRID["play_fit_gap_m"]
#: why these guards: the statistic (``play_fit_guard.still_misfit``: the loaded links' robust RMS off
#: one level plane through the still start) is 0.9-3.8 mm on the family's level members but
#: ``sand_g2_play`` (8.1 mm), 16.5 mm on ``ripples``, 6.6-10.7 mm on the 5 deg slopes, 14.0-23.1 mm
#: on the 10 deg ones (``benchmarks/play_fit_guard.py``): 12 mm parts ripples and the steep slopes
#: from every level member, 6 mm is stricter. The guard comes before None: a guard that leaves
#: every training member's fit in place
#: scores exactly as no guard, and such a tie keeps it (the check of the fit's own assumption
#: stands where the training members give no evidence against it); None is chosen only where it
#: scores strictly better on the training members
FIT_GUARDS = GRID["play_fit_guard"]
#: why these margins: the loaded end at a joint of ``rigid_stiff_round`` lay 1-1.5 mm below the
#: hovering one, the kinematic gap's error is about 2 mm (``junction``); 0.5-2 mm bracket both
JUNCTIONS = GRID["junction_margin_m"]
#: kinds of ground whose gap mid-point may also be a fraction of the trial's own stance depth
#: (see ``depth``): the grid then offers ``depth_fraction`` in place of a fixed mid-point
DEPTH_GROUNDS = ("deformable",)
#: kinds of ground where the study can read every member's joint compliance and gap level
#: (``read_member(rigid_calibration=True)``, see ``compliance``) and then offers gap mid-points
#: as a fraction of that level (``GapFusion.depth_fraction`` there) beside the fixed ones
LEVEL_GROUNDS = ("rigid",)
TARGETS = {"state_f1": 0.85, "onset_f1_5pct": 0.8, "duty_error": 0.05, "first_liftoff_s": 0.1, "rtf": 10.0}
MAIN, BASELINE = "observer", "threshold"
SKIP_S = 0.5  # the drop onto the ground at the very start is not scored
#: a held-out member's detection is timed this many times and the least CPU time kept (as
#: ``timeit`` does: the other jobs on a shared machine only ever add to it)
TIMING_REPEATS = 3


class FamilyLog(NamedTuple):
    """One member's log: name, kind of ground (``rigid`` / ``sand``), gait frequency (Hz),
    still start (s), whether constants are chosen on it, the log, and its description."""

    name: str
    ground: str
    freq_hz: float
    still_s: float
    train: bool
    path: Path
    description: dict[str, Any]


@dataclass(frozen=True)
class MemberRun:
    """One member's log read as the stage reads it, and its truth (for scoring)."""

    member: FamilyLog
    motion: MotionInput
    model: ChainModel
    params: dict[str, Any]
    truth: ContactTruth
    mass_kg: float
    period_s: float
    body_source: str


MOTIONS = ("estimate", "imu")


def read_member(member: FamilyLog, motion_source: str = "imu", joint_truth: bool = False,
                rigid_calibration: bool = False, play_fit_plane: str = "level") -> MemberRun:
    """Open a member's log and prepare the detector's input: the head motion from the head
    estimator (``estimate``) or from the IMU alone (``imu``). ``joint_truth`` (an oracle, for
    the study only): the true link angles in place of the measured shaft angles, and no
    backlash correction (see :func:`true_link_angles`). ``rigid_calibration``: on
    :data:`LEVEL_GROUNDS` every force fit also reads the joints' compliance and the gap level
    (``ResidualDetector.rigid_calibration``, see ``compliance``). ``play_fit_plane``: the plane
    of every play fit run on the member (``ResidualDetector.play_fit_plane``; ``level`` the default)."""
    if motion_source not in MOTIONS:
        raise ContactError(f"motion source {motion_source!r}; choose one of {', '.join(MOTIONS)}")
    trial = open_trial(member.path)
    config = ContactConfig(play_fit=False, junction=False)  # the study offers both through its grid
    body = body_model(trial, config, COBRA)
    if motion_source == "estimate":
        estimate = estimate_trial(trial, EstimateConfig(sensors=("imu",)))
        motion = motion_of(trial, body.spec, estimate)
    else:
        motion = motion_from_trial(trial, body.spec.n_joints)
    params = detector_params(config, trial, body)
    if rigid_calibration and params.get("ground") in LEVEL_GROUNDS:  # every fit then reads the gap level
        params["rigid_calibration"] = True
    if play_fit_plane != "level":
        params["play_fit_plane"] = play_fit_plane
    if joint_truth:
        motion = replace(motion, q_rad=true_link_angles(trial, motion.t_s, body.spec.n_joints))
        params = {**params, "backlash_rad": None}
    return MemberRun(member, motion, ChainModel.from_spec(body.spec), params,
                     truth_from_trial(trial, body.spec.n_modules), body.spec.total_mass_kg, 1.0 / member.freq_hz,
                     body.source)


def truth_table(trial: Any, role: str, needs: str) -> tuple[Any, FloatArray]:
    """A log's truth table ``role`` (``groundtruth_...``) and its stamps in s since the first
    ``joint_states`` stamp (the detector's clock); ``needs``: who needs it, for the error.

    Raises
    ------
    ContactError
        The log has no such role (only a simulated log has truth).
    """
    if role not in trial.roles:
        topic = "/" + role.replace("groundtruth_", "groundtruth/", 1)
        raise ContactError(f"{trial.source}: no {topic} role; {needs} (a simulated log of the stand-in family "
                           "has it)")
    table = trial.table(role)
    t0 = int(trial.table("joint_states")["t_ns"].iloc[0])
    return table, (table["t_ns"].to_numpy(np.int64) - t0) * 1e-9


def true_link_angles(trial: Any, t_s: FloatArray, n_joints: int) -> FloatArray:
    """The log's true link angles (``groundtruth_joint_states``, the simulator's joints behind
    the gear play) at the detector's stamps ``t_s`` (s since the first ``joint_states``
    stamp), (N, J) rad: how much of a miss the joint-angle error behind the play makes."""
    js, t_true = truth_table(trial, "groundtruth_joint_states", "the joint-truth oracle needs one")
    q, _, _ = joint_arrays(js, n_joints)
    return np.stack([np.interp(t_s, t_true, q[:, k]) for k in range(n_joints)], axis=1)


def detect(run: MemberRun, method: str, fusion: GapFusion | None = None,
           play_fraction: float | None = None, fit: ForceFit | None = None,
           blend_periods: float | None = PLAY_BLEND_PERIODS, play_fit: float | None = None,
           play_fit_guard: float | None = None) -> tuple[ContactEstimate, float]:
    """Run one detector on a member (``play_fraction``: the still start's hold, see
    ``still``; None: the detector's default; ``blend_periods``: the play operator's hand-over,
    None: no operator); the estimate and its CPU time (s). ``fit``: the member's force fit
    (:func:`force_fit`, of the same hold and hand-over) to decide from instead of fitting
    again (the grid's fusions differ only in how they decide); ``play_fit``: the contact
    constraint's gap scatter (m; None: off; see ``play_fit``); ``play_fit_guard``: its guard
    (m; None: none)."""
    params = {} if method == BASELINE else {**_fit_params(run, play_fraction, blend_periods, play_fit, play_fit_guard),
                                           **({"fusion": fusion} if fusion else {})}
    c0 = time.process_time()
    detector = make_detector(method, run.model, **params)
    if fit is not None and isinstance(detector, ResidualDetector):
        est = detector.decide(fit, run.period_s)
    else:
        est = detector.detect(run.motion, run.period_s)
    return est, time.process_time() - c0


def _fit_params(run: MemberRun, play_fraction: float | None, blend_periods: float | None,
                play_fit: float | None = None, play_fit_guard: float | None = None) -> dict[str, Any]:
    # the member's detector parameters with the still start's hold, the play operator's hand-over
    # and the play fit (only where set: the shipped detector's parameters unchanged)
    return {**run.params, **({} if play_fraction is None else {"still_play_fraction": play_fraction}),
            "still_play_blend_periods": blend_periods,
            **({} if play_fit is None else {"play_fit_gap_m": play_fit}),
            **({} if play_fit_guard is None else {"play_fit_guard": play_fit_guard})}


def timed(run: MemberRun, method: str, fusion: GapFusion | None = None, play_fraction: float | None = None,
          blend_periods: float | None = PLAY_BLEND_PERIODS, play_fit: float | None = None,
          play_fit_guard: float | None = None) -> tuple[ContactEstimate, float]:
    """:func:`detect` run :data:`TIMING_REPEATS` times: the estimate and the least CPU time (s)."""
    runs = [detect(run, method, fusion, play_fraction, None, blend_periods, play_fit, play_fit_guard)
            for _ in range(TIMING_REPEATS)]
    return runs[0][0], min(cpu for _, cpu in runs)


def force_fit(run: MemberRun, play_fraction: float | None = None,
              blend_periods: float | None = PLAY_BLEND_PERIODS, play_gap_sigma: bool = False,
              play_fit: float | None = None, first: ForceFit | None = None) -> ForceFit:
    """The main detector's force fit of a member (with its stance depth where its ground's
    fusion reads one), for the grid's candidates to decide from; ``play_fraction`` and
    ``blend_periods`` as in :func:`detect` (the play operator runs until the hold ends);
    ``play_gap_sigma``: the fit also carries the gaps' play uncertainty, which the grid's
    ``play_sigma`` candidates read (see :func:`grid`); ``play_fit`` as in
    :func:`detect`; ``first``: with ``play_fit``, the fit of the same settings without it (its
    first pass, reused)."""
    detector = make_detector(MAIN, run.model, **_fit_params(run, play_fraction, blend_periods, play_fit),
                             play_gap_sigma=play_gap_sigma)
    if not isinstance(detector, ResidualDetector):  # pragma: no cover - MAIN is a residual detector
        raise ContactError(f"{MAIN} is not a residual detector")
    return detector.fit(run.motion, first)


def scores(run: MemberRun, est: ContactEstimate, cpu_s: float) -> dict[str, Any]:
    """Every figure of one estimate: stance at each weight fraction, raw, still-start lift-off."""
    stance = score_stance(est.state, est.t_s, run.truth, run.mass_kg, run.period_s, t_from_s=SKIP_S)
    raw = score_estimate(est, run.truth, t_from_s=SKIP_S)
    lift = still_start_liftoff(est.state, est.t_s, run.truth, run.mass_kg, run.member.still_s)
    row: dict[str, Any] = {"member": run.member.name, "ground": run.member.ground, "method": est.method,
                           "body_model": run.body_source, "rtf_cpu": run.motion.duration_s / max(cpu_s, 1e-9)}
    for s in stance:
        pct = f"{round(100 * s.weight_fraction)}pct"
        row[f"state_f1_{pct}"] = s.state_f1
        row[f"duty_error_{pct}"] = s.duty_error
        for tol, v in s.onset_f1.items():
            row[f"onset_f1_{tol}_{pct}"] = v
        for tol, v in s.liftoff_f1.items():
            row[f"liftoff_f1_{tol}_{pct}"] = v
    row.update({"raw_state_f1": raw.state_f1, "raw_onset_f1_50ms": raw.onset_f1, "raw_duty_error": raw.duty_error,
                "first_liftoff_error_s": lift.first_error_s, "liftoff_median_abs_error_s": lift.median_abs_error_s,
                "liftoff_links_within_100ms": lift.within_target, "still_down_fraction": lift.down_fraction,
                "still_start_end_s": est.thresholds.get("still_start_end_s"),
                "stance_depth_m": est.thresholds.get("stance_depth_m"),
                "gap_mid_m": (est.thresholds.get("gap_fusion") or {}).get("gap_mid_m")})
    return row


def objective(row: dict[str, Any]) -> float:
    """What the grid maximises on the training members: stance state F1 + onset F1 + lift-off
    F1 (2 % of the weight, 5 % of the period) less twice the duty error."""
    return float(row["state_f1_2pct"] + row["onset_f1_5pct_2pct"] + row["liftoff_f1_5pct_2pct"]
                 - 2.0 * row["duty_error_2pct"])


def hold_objective(row: dict[str, Any]) -> float:
    """What the still-start hold is chosen by: :func:`objective` less the error (s) of the
    first lift-off after the still start (1 s where it is missed)."""
    lift = row["first_liftoff_error_s"]
    miss = abs(lift) if np.isfinite(lift) else 1.0
    return objective(row) - min(miss, 1.0)


def force_terms() -> list[tuple[float | None, float | None]]:
    """The grid's (force_weight_fraction, gap_clip_on) pairs."""
    return list(itertools.product(GRID["force_weight_fraction"], GRID["gap_clip_on"]))


def grid_values(key: str) -> list[float]:
    """The grid's values of ``key`` (None left out), as floats."""
    return [float(v) for v in GRID[key] if v is not None]


def fixed_candidates(plays: Sequence[bool] = (False,)) -> list[GapFusion]:
    """The grid's fusions with a fixed gap mid-point (``plays``: the ``play_sigma`` settings)."""
    return [GapFusion(gap_mid_m=mid, gap_scale_m=scale * mid, switch_cost=cost, force_weight_fraction=fw,
                      gap_clip_on=cap, play_sigma=play)
            for play, mid, scale, cost, (fw, cap) in itertools.product(
                plays, grid_values("gap_mid_m"), grid_values("gap_scale"), grid_values("switch_cost"),
                force_terms())]


def play_sigmas() -> list[bool]:
    """The grid's ``play_sigma`` settings (see ``play_gap``), off first."""
    return [bool(v) for v in GRID["play_sigma"]]


def depth_candidates(kind: str, fallback_mid_m: float, plays: Sequence[bool] = (False,)) -> list[GapFusion]:
    """The grid's fusions whose mid-point is a fraction of the trial's own length: its stance
    depth on deformable ground (see ``depth``; ``depth_fraction``), the loaded links' gap level
    on rigid ground (see ``compliance``; ``level_fraction``); ``fallback_mid_m`` where a trial's
    length is not found; ``plays``: the ``play_sigma`` settings (see :func:`grid`)."""
    key = "level_fraction" if kind in LEVEL_GROUNDS else "depth_fraction"
    return [GapFusion(gap_mid_m=fallback_mid_m, gap_scale_m=scale * fallback_mid_m, switch_cost=cost,
                      depth_fraction=f, force_weight_fraction=fw, gap_clip_on=cap, play_sigma=play)
            for play, f, scale, cost, (fw, cap) in itertools.product(
                plays, grid_values(key), grid_values("gap_scale"), grid_values("switch_cost"), force_terms())]


def fusion_of(c: dict[str, Any]) -> GapFusion:
    """The fusion of a row of the grid's table (its fields by name; others ignored)."""
    return GapFusion(**{f.name: c[f.name] for f in fields(GapFusion) if f.name in c})


def grid(levels: bool = False, blends: bool = False, plays: bool = False, fits: bool = False,
         guards: bool = False) -> Grid:
    """The study's candidates (:data:`GRID`) for :func:`score_folds.choose_kind`; ``levels``:
    also mid-points as fractions of the gap level on :data:`LEVEL_GROUNDS` (whose fits then
    read it); ``blends``: the play operator's hand-overs (:data:`HAND_OVERS`) chosen with the
    hold (their rows need a force fit per hold and hand-over: ``score_study.GridRows``);
    ``plays``: every fusion also with the gap weighed by the play's uncertainty
    (:func:`play_sigmas`; the fits then carry it, see :func:`force_fit`); ``fits``: the contact
    constraint's gap scatters (:data:`PLAY_FITS`, None off), each with its own fits (see
    ``score_folds.choose_kind``); ``guards``: with ``fits``, each scatter also with each guard
    (:data:`FIT_GUARDS`, None none; its fit the scatter's or its first pass)."""
    settings = play_sigmas() if plays else [False]
    return Grid(fixed_candidates(settings), functools.partial(depth_candidates, plays=settings),
                DEPTH_GROUNDS + (LEVEL_GROUNDS if levels else ()),
                grid_values("still_play_fraction"), PLAY_FRACTION, HAND_OVERS if blends else (),
                PLAY_BLEND_PERIODS, PLAY_FITS if fits else (None,), FIT_GUARDS if fits and guards else (None,))


def fusion_for(choice: dict[str, Any], run: MemberRun) -> GapFusion | None:
    """The chosen constants for a member's kind of ground (the built-in ones if no training
    member had that kind; None for force alone)."""
    kind = run.params.get("ground")
    if kind is None:
        return None
    c = choice.get(kind, {}).get("chosen")
    if c is None:
        return GAP_FUSION[kind]
    return fusion_of(c)


def play_fraction_for(choice: dict[str, Any], run: MemberRun) -> float | None:
    """The chosen still-start play fraction for a member's kind of ground (None: the default)."""
    c = choice.get(run.params.get("ground") or "none", {}).get("chosen") or {}
    f = c.get("still_play_fraction")
    return None if f is None else float(f)


def blend_for(choice: dict[str, Any], run: MemberRun) -> float | None:
    """The chosen hand-over of the play operator (gait periods; None: no operator) for a
    member's kind of ground (the detector's default where none was chosen)."""
    c = choice.get(run.params.get("ground") or "none", {}).get("chosen") or {}
    if "still_play_blend_periods" not in c:
        return PLAY_BLEND_PERIODS
    b = c["still_play_blend_periods"]
    return None if b is None else float(b)


def play_fit_for(choice: dict[str, Any], run: MemberRun) -> float | None:
    """The chosen gap scatter of the contact constraint (m; None: off, also where none was
    chosen) for a member's kind of ground."""
    return _chosen_number(choice, run, "play_fit_gap_m")


def play_fit_guard_for(choice: dict[str, Any], run: MemberRun) -> float | None:
    """The chosen guard of the play fit (m; None: none, also where none was chosen)
    for a member's kind of ground."""
    return _chosen_number(choice, run, "play_fit_guard")


def _chosen_number(choice: dict[str, Any], run: MemberRun, key: str) -> float | None:
    c = choice.get(run.params.get("ground") or "none", {}).get("chosen") or {}
    v = c.get(key)
    return None if v is None else float(v)


def checks(main: dict[str, Any], base: dict[str, Any]) -> dict[str, bool]:
    """Issue 12's targets on one held-out member, and whether the observer beats the baseline
    on every figure (higher F1, lower duty error, lower lift-off error)."""
    out = {f"state_f1_{p}": main[f"state_f1_{p}"] >= TARGETS["state_f1"]
           for p in (f"{round(100 * f)}pct" for f in WEIGHT_FRACTIONS)}
    out["onset_f1_5pct"] = main["onset_f1_5pct_2pct"] >= TARGETS["onset_f1_5pct"]
    out["duty_error"] = main["duty_error_2pct"] <= TARGETS["duty_error"]
    out["first_liftoff"] = bool(abs(main["first_liftoff_error_s"]) <= TARGETS["first_liftoff_s"])
    higher = [k for k in main if k.startswith(("state_f1", "onset_f1", "liftoff_f1", "raw_state", "raw_onset"))]
    lower = [k for k in main if k.startswith(("duty_error", "raw_duty"))]
    beats = all(main[k] > base[k] for k in higher) and all(main[k] < base[k] for k in lower)
    b_lift = base["first_liftoff_error_s"]
    out["beats_baseline"] = bool(beats and (not np.isfinite(b_lift) or abs(main["first_liftoff_error_s"]) < abs(b_lift)))
    return out


def member_line(row: dict[str, Any]) -> str:
    return (f"{row['member']:20s} {row['method']:9s} stance F1 {row['state_f1_1pct']:.3f}/{row['state_f1_2pct']:.3f}/"
            f"{row['state_f1_5pct']:.3f} onset F1 50ms {row['onset_f1_50ms_2pct']:.2f} 5% {row['onset_f1_5pct_2pct']:.2f}"
            f" liftoff 5% {row['liftoff_f1_5pct_2pct']:.2f} duty err {row['duty_error_2pct']:.3f} | raw F1 "
            f"{row['raw_state_f1']:.3f} onset {row['raw_onset_f1_50ms']:.2f} duty {row['raw_duty_error']:.3f} | "
            f"first lift-off {1000 * row['first_liftoff_error_s']:+.0f} ms, links within 100 ms "
            f"{row['liftoff_links_within_100ms']:.2f} | rtf {row['rtf_cpu']:.0f}")


def misses_line(m: OnsetMisses, ceiling: dict[str, float]) -> str:
    return (f"{'':20s} onsets (2 %, 5 % of the period) true {m.n_true} est {m.n_est} matched {m.matched} | "
            f"timing {m.timing} | split {m.split} spurious stance {m.spurious_stance} other {m.other_est} | "
            f"merged {m.merged} missed {m.missed} (lengths {', '.join(f'{d:.2f}' for d in m.missed_durations_s)} s)"
            f" other {m.other_true} | true swings < {m.short_swing_s:.2f} s: {m.true_short_swings} | truth at 1 % "
            f"vs 2 % / 5 %: {ceiling['2pct_5pct']:.2f} / {ceiling['5pct_5pct']:.2f}, with the short swings filled "
            f"{ceiling.get('short_swings_filled_5pct', float('nan')):.2f}")
