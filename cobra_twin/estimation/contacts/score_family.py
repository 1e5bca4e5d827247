"""The leave-out robustness study of the contact stage on the family of stand-ins (issue 12).

Reads contact truth (scoring only). Every member (:class:`FamilyLog`: a log of the family
of :mod:`cobra_twin.datasets.standin_family`, which the benchmark generates; estimation does
not import the log generators) is run from its own log as the stage runs it: the body model
from the log's robot description, the kind of ground from its metadata, the head's attitude,
rate and velocity from the detector's own filter on the IMU (``motion_source="imu"``), or from
the head estimator as ``analyze`` feeds it (``"estimate"``; on the family's logs, whose images
are black, that is its error-state filter on the IMU alone: dead reckoning, no VO). The residual
detector's gap-fusion constants (per kind of ground) are chosen by a grid search (:data:`GRID`,
objective :func:`objective`), then, with them, the still start's hold (:func:`hold_objective`),
on the training members of a fold (:mod:`score_folds`), and every figure is measured on that
fold's held-out members only, for the observer and for the |torque| threshold baseline, at 1, 2
and 5 % of the weight; the raw per-sample figures (the simulator's own contact flags) are printed
beside them, and where the observer's onsets are missed (``score_stance.onset_misses``: timing,
split, spurious, merged, missed) beside how far the truth's own stance definition moves them
(``definition_ceiling``).

Protocols (``protocol``). ``leave-one-out`` (the default, cross-validation): every member is
held out once and scored with constants chosen on all the other members of its kind of ground
(rigid, ripples among them, or sand). It is the better estimate of how the constants carry to a
robot and ground they were not tuned on: every choice rests on 4-5 members instead of one, so
one member's quirks weigh a quarter or a fifth of it, not all of it (the single-train choice is
one member's optimum, and the folds show the optimum moves with the members it is taken on);
every member gets a held-out score (11, not 9: the nominal members are scored too); and how far
the folds' choices agree (``stability``) says whether an optimum belongs to the kind of ground or
to a member. What it scores is the choosing (grid, objective, members of a kind), not one set
of constants: each fold may choose differently, and the constants all members of a kind would
give (``choice_on_all``) have no held-out score. ``single-train``: constants chosen on the members ``FamilyLog.train`` marks (one per
kind), the others scored, kept to compare figures. Each member's force fit
(``ResidualDetector.fit``) is computed once and each candidate decided from it once per member
(:class:`GridRows`, the objective from the figures it reads alone); a fold only averages those
rows over its training members. So the cross-validated study decides every candidate on all
11 members instead of 2, and no more (``cpu_s`` in the output: its CPU time, read, choice and
scoring apart). The speed (``rtf``: trial length over detection CPU time) is the least of
:data:`TIMING_REPEATS` runs.
"""

from __future__ import annotations

import itertools
import json
import sys
import time
from collections.abc import Sequence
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
from cobra_twin.estimation.contacts.score_folds import (
    Fold,
    Grid,
    KindChoice,
    all_members_fold,
    choose_fold,
    folds_for,
    stability,
)
from cobra_twin.estimation.contacts.score_stance import (
    WEIGHT_FRACTIONS,
    OnsetMisses,
    StanceRule,
    clean_phases,
    definition_ceiling,
    diagnose_onsets,
    score_phases,
    score_stance,
    still_start_liftoff,
    true_stance,
)
from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.still import PLAY_FRACTION
from cobra_twin.estimation.contacts.stage import ContactConfig, body_model, detector_params, motion_of
from cobra_twin.estimation.pipeline import EstimateConfig, estimate_trial
from cobra_twin.ingest import open_trial
from cobra_twin.model.spec import COBRA

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the grid the fusion constants are chosen from: gap mid-point (m), scale (fraction of the
#: mid-point), switch cost
GRID: dict[str, tuple[float | None, ...]] = {"gap_mid_m": (0.006, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06),
                                      "gap_scale": (0.3, 0.6), "switch_cost": (5.0, 10.0, 20.0),
                                      "depth_fraction": (0.6, 0.7, 0.8, 0.9, 1.0),
                                      "still_play_fraction": (0.0, 0.5, 1.0, 1.5),
                                      # the force term's mid-point at least this share of the weight
                                      # (None: noise-based alone), the gap's evidence for contact capped
                                      "force_weight_fraction": (None, 0.02), "gap_clip_on": (None, 1.0)}
#: kinds of ground whose gap mid-point may also be a fraction of the trial's own stance depth
#: (see ``depth``): the grid then offers ``depth_fraction`` in place of a fixed mid-point
DEPTH_GROUNDS = ("deformable",)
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


def read_member(member: FamilyLog, motion_source: str = "imu", joint_truth: bool = False) -> MemberRun:
    """Open a member's log and prepare the detector's input: the head motion from the head
    estimator (``estimate``) or from the IMU alone (``imu``). ``joint_truth`` (an oracle, for
    the study only): the true link angles in place of the measured shaft angles, and no
    backlash correction (see :func:`true_link_angles`)."""
    if motion_source not in MOTIONS:
        raise ContactError(f"motion source {motion_source!r}; choose one of {', '.join(MOTIONS)}")
    trial = open_trial(member.path)
    config = ContactConfig()
    body = body_model(trial, config, COBRA)
    if motion_source == "estimate":
        estimate = estimate_trial(trial, EstimateConfig(sensors=("imu",)))
        motion = motion_of(trial, body.spec, estimate)
    else:
        motion = motion_from_trial(trial, body.spec.n_joints)
    params = detector_params(config, trial, body)
    if joint_truth:
        motion = replace(motion, q_rad=true_link_angles(trial, motion.t_s, body.spec.n_joints))
        params = {**params, "backlash_rad": None}
    return MemberRun(member, motion, ChainModel.from_spec(body.spec), params,
                     truth_from_trial(trial, body.spec.n_modules), body.spec.total_mass_kg, 1.0 / member.freq_hz,
                     body.source)


def true_link_angles(trial: Any, t_s: FloatArray, n_joints: int) -> FloatArray:
    """The log's true link angles (``groundtruth_joint_states``, the simulator's joints behind
    the gear play) at the detector's stamps ``t_s`` (s since the first ``joint_states``
    stamp), (N, J) rad: how much of a miss the joint-angle error behind the play makes."""
    if "groundtruth_joint_states" not in trial.roles:
        raise ContactError(f"{trial.source}: no /groundtruth/joint_states role; the joint-truth oracle needs one "
                           "(a simulated log of the stand-in family has it)")
    js = trial.table("groundtruth_joint_states")
    t0 = int(trial.table("joint_states")["t_ns"].iloc[0])
    t_true = (js["t_ns"].to_numpy(np.int64) - t0) * 1e-9
    q, _, _ = joint_arrays(js, n_joints)
    return np.stack([np.interp(t_s, t_true, q[:, k]) for k in range(n_joints)], axis=1)


def detect(run: MemberRun, method: str, fusion: GapFusion | None = None,
           play_fraction: float | None = None, fit: ForceFit | None = None) -> tuple[ContactEstimate, float]:
    """Run one detector on a member (``play_fraction``: the still start's hold, see
    ``still``; None: the detector's default); the estimate and its CPU time (s). ``fit``: the
    member's force fit (:func:`force_fit`) to decide from instead of fitting again (the grid's
    candidates differ only in how they decide)."""
    params = {} if method == BASELINE else {**run.params, **({"fusion": fusion} if fusion else {}),
                                           **({} if play_fraction is None else {"still_play_fraction": play_fraction})}
    c0 = time.process_time()
    detector = make_detector(method, run.model, **params)
    if fit is not None and isinstance(detector, ResidualDetector):
        est = detector.decide(fit, run.period_s)
    else:
        est = detector.detect(run.motion, run.period_s)
    return est, time.process_time() - c0


def timed(run: MemberRun, method: str, fusion: GapFusion | None = None,
          play_fraction: float | None = None) -> tuple[ContactEstimate, float]:
    """:func:`detect` run :data:`TIMING_REPEATS` times: the estimate and the least CPU time (s)."""
    runs = [detect(run, method, fusion, play_fraction) for _ in range(TIMING_REPEATS)]
    return runs[0][0], min(cpu for _, cpu in runs)


def force_fit(run: MemberRun) -> ForceFit:
    """The main detector's force fit of a member (with its stance depth where its ground's
    fusion reads one), for the grid's candidates to decide from."""
    detector = make_detector(MAIN, run.model, **run.params)
    if not isinstance(detector, ResidualDetector):  # pragma: no cover - MAIN is a residual detector
        raise ContactError(f"{MAIN} is not a residual detector")
    return detector.fit(run.motion)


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


def _force_terms() -> list[tuple[float | None, float | None]]:
    return list(itertools.product(GRID["force_weight_fraction"], GRID["gap_clip_on"]))


def _grid(key: str) -> list[float]:
    return [float(v) for v in GRID[key] if v is not None]


def fixed_candidates() -> list[GapFusion]:
    """The grid's fusions with a fixed gap mid-point."""
    return [GapFusion(gap_mid_m=mid, gap_scale_m=scale * mid, switch_cost=cost, force_weight_fraction=fw,
                      gap_clip_on=cap)
            for mid, scale, cost, (fw, cap) in itertools.product(_grid("gap_mid_m"), _grid("gap_scale"),
                                                                  _grid("switch_cost"), _force_terms())]


def depth_candidates(fallback_mid_m: float) -> list[GapFusion]:
    """The grid's fusions whose mid-point is a fraction of the trial's stance depth (see
    ``depth``), ``fallback_mid_m`` where a trial's depth is not found."""
    return [GapFusion(gap_mid_m=fallback_mid_m, gap_scale_m=scale * fallback_mid_m, switch_cost=cost,
                      depth_fraction=f, force_weight_fraction=fw, gap_clip_on=cap)
            for f, scale, cost, (fw, cap) in itertools.product(_grid("depth_fraction"), _grid("gap_scale"),
                                                                _grid("switch_cost"), _force_terms())]


def fusion_of(c: dict[str, Any]) -> GapFusion:
    """The fusion of a row of the grid's table (its fields by name; others ignored)."""
    return GapFusion(**{f.name: c[f.name] for f in fields(GapFusion) if f.name in c})


def grid() -> Grid:
    """The study's candidates (:data:`GRID`) for :func:`score_folds.choose_kind`."""
    return Grid(fixed_candidates(), depth_candidates, DEPTH_GROUNDS, _grid("still_play_fraction"), PLAY_FRACTION)


#: the weight fraction and onset tolerance :func:`objective` reads (stance at 2 % of the weight,
#: 5 % of the period)
OBJECTIVE_RULE, OBJECTIVE_TOL = StanceRule(weight_fraction=0.02), "5pct"


def fusion_objective(run: MemberRun, est: ContactEstimate, true_state: BoolArray) -> float:
    """:func:`objective` of one estimate from the figures it reads alone, ``true_state``
    (N, L) the member's true stance by :data:`OBJECTIVE_RULE` at ``est.t_s`` (computed once
    per member): what :func:`scores` gives, at a third of its cost (the grid's bulk)."""
    sel = est.t_s >= SKIP_S
    s = score_phases(clean_phases(est.state, est.t_s, OBJECTIVE_RULE)[sel], true_state[sel], est.t_s[sel],
                     run.period_s, OBJECTIVE_RULE.weight_fraction)
    return objective({"state_f1_2pct": s.state_f1, "onset_f1_5pct_2pct": s.onset_f1[OBJECTIVE_TOL],
                      "liftoff_f1_5pct_2pct": s.liftoff_f1[OBJECTIVE_TOL], "duty_error_2pct": s.duty_error})


def _decided_as(fusion: GapFusion, fit: ForceFit) -> GapFusion:
    # a depth fusion decides as its fixed fusion at the fit's stance depth (ResidualDetector.decide):
    # depth candidates that differ only in the fallback mid-point share one row where the depth is found
    if fusion.depth_fraction is None or fit.depth is None:
        return fusion
    return fusion.at_depth(fit.depth.depth_m)


class GridRows:
    """Each member's force fit (:func:`force_fit`) and true stance by :data:`OBJECTIVE_RULE`,
    once, and each (member, fusion, hold) candidate's objective once, shared by every fold (a
    :data:`score_folds.RowOf`: :func:`fusion_objective` where the hold is None, else
    :func:`hold_objective`). ``cpu_s``: the CPU time spent in them (s)."""

    def __init__(self, runs: Sequence[MemberRun]) -> None:
        self._runs = {r.member.name: r for r in runs}
        self._fits: dict[str, ForceFit] = {}
        self._true: dict[str, BoolArray] = {}
        self._rows: dict[tuple[str, GapFusion, float | None], float] = {}
        self.cpu_s = 0.0

    def __call__(self, name: str, fusion: GapFusion, play_fraction: float | None) -> float:
        c0, run = time.process_time(), self._runs[name]
        if name not in self._fits:
            self._fits[name] = force_fit(run)
        key = (name, _decided_as(fusion, self._fits[name]), play_fraction)
        if key not in self._rows:
            est, _ = detect(run, MAIN, fusion, play_fraction, self._fits[name])
            if play_fraction is not None:
                self._rows[key] = hold_objective(scores(run, est, 0.0))
            else:
                if name not in self._true:
                    self._true[name] = true_stance(run.truth, est.t_s, run.mass_kg * GRAVITY_MPS2, OBJECTIVE_RULE)
                self._rows[key] = fusion_objective(run, est, self._true[name])
        self.cpu_s += time.process_time() - c0
        return self._rows[key]

    @property
    def counts(self) -> dict[str, int]:
        """How many force fits and candidate rows were computed."""
        return {"fits": len(self._fits), "rows": len(self._rows)}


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


def _line(row: dict[str, Any]) -> str:
    return (f"{row['member']:20s} {row['method']:9s} stance F1 {row['state_f1_1pct']:.3f}/{row['state_f1_2pct']:.3f}/"
            f"{row['state_f1_5pct']:.3f} onset F1 50ms {row['onset_f1_50ms_2pct']:.2f} 5% {row['onset_f1_5pct_2pct']:.2f}"
            f" liftoff 5% {row['liftoff_f1_5pct_2pct']:.2f} duty err {row['duty_error_2pct']:.3f} | raw F1 "
            f"{row['raw_state_f1']:.3f} onset {row['raw_onset_f1_50ms']:.2f} duty {row['raw_duty_error']:.3f} | "
            f"first lift-off {1000 * row['first_liftoff_error_s']:+.0f} ms, links within 100 ms "
            f"{row['liftoff_links_within_100ms']:.2f} | rtf {row['rtf_cpu']:.0f}")


def _misses_line(m: OnsetMisses, ceiling: dict[str, float]) -> str:
    return (f"{'':20s} onsets (2 %, 5 % of the period) true {m.n_true} est {m.n_est} matched {m.matched} | "
            f"timing {m.timing} | split {m.split} spurious stance {m.spurious_stance} other {m.other_est} | "
            f"merged {m.merged} missed {m.missed} (lengths {', '.join(f'{d:.2f}' for d in m.missed_durations_s)} s)"
            f" other {m.other_true} | true swings < {m.short_swing_s:.2f} s: {m.true_short_swings} | truth at 1 % "
            f"vs 2 % / 5 %: {ceiling['2pct_5pct']:.2f} / {ceiling['5pct_5pct']:.2f}, with the short swings filled "
            f"{ceiling.get('short_swings_filled_5pct', float('nan')):.2f}")


def _read_all(logs: Sequence[FamilyLog], motion_source: str, joint_truth: bool) -> list[MemberRun]:
    runs = []
    for m in logs:
        t0 = time.perf_counter()
        runs.append(read_member(m, motion_source, joint_truth))
        print(f"{m.name}: {m.path.name} read in {time.perf_counter() - t0:.1f} s, body model: {runs[-1].body_source}",
              file=sys.stderr)
    return runs


def kind_of(run: MemberRun) -> str:
    """A member's kind of ground as the constants are chosen per kind (``none``: force alone)."""
    return str(run.params.get("ground") or "none")


def _json_choice(choice: dict[str, KindChoice]) -> dict[str, Any]:
    return {kind: {"members": list(c.members), "chosen": c.chosen} for kind, c in choice.items()}


def score_member(run: MemberRun, choice: dict[str, Any]) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """One held-out member scored with a fold's choice (JSON-shaped: kind -> ``chosen``):
    its per-member entry (checks, observer and baseline figures, onset misses, the truth's
    ceiling) and its two rows (observer, baseline); the lines printed on stderr."""
    est, cpu = timed(run, MAIN, fusion_for(choice, run), play_fraction_for(choice, run))
    main = scores(run, est, cpu)
    base = scores(run, *detect(run, BASELINE))
    misses = diagnose_onsets(est.state, est.t_s, run.truth, run.mass_kg, run.period_s, t_from_s=SKIP_S)
    ceiling = definition_ceiling(run.truth, est.t_s, run.mass_kg, run.period_s, t_from_s=SKIP_S)
    print(_line(main) + "\n" + _line(base) + "\n" + _misses_line(misses, ceiling), file=sys.stderr)
    entry = {"ground": run.member.ground, "checks": checks(main, base), "observer": main, "baseline": base,
             "onset_misses": misses.to_dict(), "definition_ceiling": ceiling,
             "chosen_on": (choice.get(kind_of(run)) or {}).get("members", [])}
    return entry, [main, base]


def leave_out_study(logs: Sequence[FamilyLog], rows_path: Path | None = None, motion_source: str = "imu",
                    joint_truth: bool = False, protocol: str = "leave-one-out") -> dict[str, Any]:
    """The whole study (see module doc) under ``protocol`` (one of ``score_folds.PROTOCOLS``):
    one JSON-able summary; ``joint_truth``: the oracle of :func:`read_member` (constants
    chosen and members scored on the true link angles)."""
    c0 = time.process_time()
    runs = _read_all(logs, motion_source, joint_truth)
    by_name = {r.member.name: r for r in runs}
    folds = folds_for(protocol, [(r.member.name, kind_of(r), r.member.train) for r in runs])
    c_read, rows_of, the_grid = time.process_time(), GridRows(runs), grid()
    rows, per_member, fold_choices = [], {}, []
    for fold in folds:
        choice = choose_fold(fold, the_grid, rows_of)
        for kind, c in choice.items():
            print(f"chosen on {list(c.members)} ({kind}): {c.chosen}", file=sys.stderr)
        fold_choices.append(choice)
        for name in fold.held_out:
            per_member[name], pair = score_member(by_name[name], _json_choice(choice))
            rows += pair
    # what every member of a kind would choose (the constants a default would ship; no held-out score)
    on_all = choose_fold(all_members_fold([(r.member.name, kind_of(r)) for r in runs]), the_grid, rows_of) \
        if protocol == "leave-one-out" else None
    cpu = {"read_s": c_read - c0, "choose_s": rows_of.cpu_s, "total_s": time.process_time() - c0, **rows_of.counts}
    print(f"study CPU {cpu['total_s']:.1f} s: reading {cpu['read_s']:.1f} s, choosing {cpu['choose_s']:.1f} s "
          f"({cpu['fits']} force fits, {cpu['rows']} candidate rows), scoring the rest", file=sys.stderr)
    if rows_path is not None:
        rows_path.write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
    summary = summarize_study(logs, protocol, list(zip(folds, fold_choices)), per_member, on_all)
    for kind, st in summary.get("stability", {}).items():
        print(f"{kind}: {st['same_as_most_common']} of {st['folds']} folds chose {st['most_common']} "
              f"({st['distinct']} distinct choices); on all members: {summary['choice_on_all'][kind]['chosen']}",
              file=sys.stderr)
    summary.update({"motion_source": motion_source, "cpu_s": cpu,
                    "joint_angles": "truth (oracle: /groundtruth/joint_states, no backlash correction)" if joint_truth
                    else "measured (shaft angles, backlash-corrected)"})
    return summary


def _choice_summary(logs: Sequence[FamilyLog], protocol: str, folds: Sequence[tuple[Fold, dict[str, KindChoice]]],
                    on_all: dict[str, KindChoice] | None) -> dict[str, Any]:
    """The choice part of the JSON: single-train, per kind (as the study always gave it);
    leave-one-out, per held-out member its fold's choice, how stable those are per kind, and
    the choice on every member of each kind."""
    if protocol != "leave-one-out":
        return {"train": [m.name for m in logs if m.train],
                "choice": {k: v for _, ch in folds for k, v in _json_choice(ch).items()}}
    per_fold = {name: {"ground": kind, **_json_choice(ch)[kind]}
                for fold, ch in folds for name in fold.held_out for kind in ch}
    return {"train": "per held-out member, every other member of its kind of ground", "choice": per_fold,
            "stability": stability([(k, c) for _, ch in folds for k, c in ch.items()]),
            "choice_on_all": _json_choice(on_all or {})}


def summarize_study(logs: Sequence[FamilyLog], protocol: str, folds: Sequence[tuple[Fold, dict[str, KindChoice]]],
                    per_member: dict[str, Any], on_all: dict[str, KindChoice] | None = None) -> dict[str, Any]:
    """The benchmark's JSON: the protocol and its choices, per held-out member its figures
    and checks, the misses."""
    failed = {n: [k for k, v in d["checks"].items() if not v] for n, d in per_member.items()}
    mains = [d["observer"] for d in per_member.values()]
    summary: dict[str, Any] = {
        "study": "leave-out", "protocol": protocol, **_choice_summary(logs, protocol, folds, on_all),
        "held_out": list(per_member), "members": {m.name: m.description for m in logs},
        "grid": GRID, "targets": TARGETS,
        "rtf": float(min(r["rtf_cpu"] for r in mains)) if mains else float("nan"),
        "held_out_min": {k: float(min(r[k] for r in mains)) for k in
                         ("state_f1_1pct", "state_f1_2pct", "state_f1_5pct", "onset_f1_5pct_2pct",
                          "raw_state_f1")} if mains else {},
        "held_out_max": {k: float(max(abs(r[k]) for r in mains)) for k in
                         ("duty_error_2pct", "first_liftoff_error_s")} if mains else {},
        "per_member": per_member, "misses": {n: f for n, f in failed.items() if f},
        # where each held-out member's onsets are missed (2 %, 5 % of the period; see score_stance.OnsetMisses)
        "onset_diagnosis": {n: {k: v for k, v in d["onset_misses"].items() if k != "missed_durations_s"}
                            for n, d in per_member.items() if "onset_misses" in d},
        "definition_ceiling": {n: d["definition_ceiling"] for n, d in per_member.items() if "definition_ceiling" in d},
    }
    summary["rtf_pass"] = summary["rtf"] >= TARGETS["rtf"]
    summary["pass"] = bool(per_member) and not summary["misses"] and summary["rtf_pass"]
    return summary
