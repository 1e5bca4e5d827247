"""The leave-out robustness study of the contact stage on the family of stand-ins (issue 12).

Reads contact truth (scoring only). Every member (:class:`FamilyLog`: a log of the family
of :mod:`cobra_twin.datasets.standin_family`, which the benchmark generates; estimation does
not import the log generators) is run from its own log as the stage runs it: the body model
from the log's robot description, the kind of ground from its metadata, the head's attitude,
rate and velocity from the detector's own filter on the IMU (``motion_source="imu"``), or from
the head estimator as ``analyze`` feeds it (``"estimate"``; on the family's logs, whose images
are black, that is its error-state filter on the IMU alone: dead reckoning, no VO). The residual
detector's gap-fusion constants (per kind of ground) are chosen on the training members by a
grid search (:data:`GRID`, objective :func:`objective`), on rigid ground then restated in
units of the training members' gap level (:func:`in_level_units`; every rigid member's fit
reads its joints' compliance and gap level, see ``compliance``); then, with them, the still
start's hold (:func:`hold_objective`); each candidate is decided from one force fit per member
(``ResidualDetector.fit`` / ``decide``). Every figure is then measured on the other members only, for the
observer and for the |torque| threshold baseline, at 1, 2 and 5 % of the weight; the raw
per-sample figures (the simulator's own contact flags) are printed beside them, and where the
observer's onsets are missed (``score_stance.onset_misses``: timing, split, spurious, merged,
missed) beside how far the truth's own stance definition moves them (``definition_ceiling``). The speed
(``rtf``: trial length over detection CPU time) is the least of :data:`TIMING_REPEATS` runs.
"""

from __future__ import annotations

import itertools
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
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
from cobra_twin.estimation.contacts.score_stance import (
    WEIGHT_FRACTIONS,
    OnsetMisses,
    definition_ceiling,
    diagnose_onsets,
    score_stance,
    still_start_liftoff,
)
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.still import PLAY_FRACTION
from cobra_twin.estimation.contacts.stage import ContactConfig, body_model, detector_params, motion_of
from cobra_twin.estimation.pipeline import EstimateConfig, estimate_trial
from cobra_twin.ingest import open_trial
from cobra_twin.model.spec import COBRA

FloatArray = NDArray[np.float64]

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
#: kinds of ground whose fusion is chosen in units of the training members' gap level (the
#: loaded links' mean gap, ``compliance.gap_level``): the best fixed mid-point's ratio to their
#: mean level becomes the fusion's ``depth_fraction``, so that every trial's mid-point and scale
#: stand in that ratio to its own level (see :func:`in_level_units`)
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
    if params.get("ground") in LEVEL_GROUNDS:  # every fit of the study reads the gap level there
        params["rigid_calibration"] = True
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


def choose(train: list[MemberRun]) -> dict[str, Any]:
    """Per kind of ground of the training members: the grid point with the best mean objective."""
    out: dict[str, Any] = {}
    for kind in sorted({r.params.get("ground") or "none" for r in train}):
        runs = [(r, force_fit(r)) for r in train if (r.params.get("ground") or "none") == kind]
        table = _evaluate(runs, fixed_candidates())
        if kind in DEPTH_GROUNDS:  # then the stance-depth fractions, the best fixed mid-point as fallback
            fixed = max(table, key=lambda t: t["objective"])
            table += _evaluate(runs, depth_candidates(fixed["gap_mid_m"]))
        best = max(table, key=lambda t: t["objective"])
        if kind in LEVEL_GROUNDS:
            best = in_level_units(runs, best)
            table.append(best)
        # then the still start's hold, with the chosen fusion (on a tie, the detector's default)
        holds = _evaluate_holds(runs, fusion_of(best))
        top = max(t["hold_objective"] for t in holds)
        hold = next((t for t in holds if t["hold_objective"] == top and t["still_play_fraction"] == PLAY_FRACTION),
                    next(t for t in holds if t["hold_objective"] == top))
        best = {**best, "still_play_fraction": hold["still_play_fraction"], "hold_objective": top}
        out[kind] = {"members": [r.member.name for r, _ in runs], "chosen": best, "grid": table + holds}
        print(f"chosen on {out[kind]['members']} ({kind}): {best}", file=sys.stderr)
    return out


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


def in_level_units(runs: list[tuple[MemberRun, ForceFit]], best: dict[str, Any]) -> dict[str, Any]:
    """The chosen fixed fusion ``best`` (a row of the grid's table) restated in units of the
    training members' mean gap level (``compliance.gap_level``): its ``depth_fraction`` is the
    mid-point over that level, its fixed mid-point kept as the fallback for a trial without a
    level; the row's objective is that of the restated fusion on the training members. ``best``
    unchanged where no training member has a level."""
    levels = [fit.compliance.gap_level_m for _, fit in runs if fit.compliance is not None]
    levels = [v for v in levels if np.isfinite(v) and v > 0]
    if not levels or best.get("depth_fraction") is not None:
        return best
    level = float(np.mean(levels))
    fusion = replace(fusion_of(best), depth_fraction=best["gap_mid_m"] / level)
    return {**_evaluate(runs, [fusion])[0], "training_gap_level_m": level}


def depth_candidates(fallback_mid_m: float) -> list[GapFusion]:
    """The grid's fusions whose mid-point is a fraction of the trial's stance depth (see
    ``depth``), ``fallback_mid_m`` where a trial's depth is not found."""
    return [GapFusion(gap_mid_m=fallback_mid_m, gap_scale_m=scale * fallback_mid_m, switch_cost=cost,
                      depth_fraction=f, force_weight_fraction=fw, gap_clip_on=cap)
            for f, scale, cost, (fw, cap) in itertools.product(_grid("depth_fraction"), _grid("gap_scale"),
                                                                _grid("switch_cost"), _force_terms())]


def _evaluate_holds(runs: list[tuple[MemberRun, ForceFit]], fusion: GapFusion) -> list[dict[str, Any]]:
    """The grid's still-start play fractions (see ``still``) with one fusion: objective of each."""
    return [{"still_play_fraction": f, "hold_objective": float(np.mean(
        [hold_objective(scores(r, *detect(r, MAIN, fusion, f, fit))) for r, fit in runs]))}
            for f in _grid("still_play_fraction")]


def fusion_of(c: dict[str, Any]) -> GapFusion:
    """The fusion of a row of the grid's table."""
    return GapFusion(gap_mid_m=c["gap_mid_m"], gap_scale_m=c["gap_scale_m"], switch_cost=c["switch_cost"],
                     depth_fraction=c.get("depth_fraction"), force_weight_fraction=c.get("force_weight_fraction"),
                     gap_clip_on=c.get("gap_clip_on"))


def _evaluate(runs: list[tuple[MemberRun, ForceFit]], fusions: list[GapFusion]) -> list[dict[str, Any]]:
    table: list[dict[str, Any]] = []
    for fusion in fusions:
        obj = [objective(scores(r, *detect(r, MAIN, fusion, fit=fit))) for r, fit in runs]
        table.append({"gap_mid_m": fusion.gap_mid_m, "gap_scale_m": fusion.gap_scale_m,
                      "switch_cost": fusion.switch_cost, "depth_fraction": fusion.depth_fraction,
                      "force_weight_fraction": fusion.force_weight_fraction, "gap_clip_on": fusion.gap_clip_on,
                      "objective": float(np.mean(obj))})
    return table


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


def leave_out_study(logs: Sequence[FamilyLog], rows_path: Path | None = None,
                    motion_source: str = "imu", joint_truth: bool = False) -> dict[str, Any]:
    """The whole study (see module doc): one JSON-able summary; ``joint_truth``: the oracle of
    :func:`read_member` (constants chosen and members scored on the true link angles)."""
    runs = []
    for m in logs:
        t0 = time.perf_counter()
        runs.append(read_member(m, motion_source, joint_truth))
        print(f"{m.name}: {m.path.name} read in {time.perf_counter() - t0:.1f} s, body model: {runs[-1].body_source}",
              file=sys.stderr)
    choice = choose([r for r in runs if r.member.train])
    rows, per_member = [], {}
    for r in runs:
        if r.member.train:
            continue
        est, cpu = timed(r, MAIN, fusion_for(choice, r), play_fraction_for(choice, r))
        main = scores(r, est, cpu)
        base = scores(r, *detect(r, BASELINE))
        rows += [main, base]
        misses = diagnose_onsets(est.state, est.t_s, r.truth, r.mass_kg, r.period_s, t_from_s=SKIP_S)
        ceiling = definition_ceiling(r.truth, est.t_s, r.mass_kg, r.period_s, t_from_s=SKIP_S)
        print(_line(main) + "\n" + _line(base) + "\n" + _misses_line(misses, ceiling), file=sys.stderr)
        per_member[r.member.name] = {"ground": r.member.ground, "checks": checks(main, base),
                                     "observer": main, "baseline": base, "onset_misses": misses.to_dict(),
                                     "definition_ceiling": ceiling}
    if rows_path is not None:
        rows_path.write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
    summary = summarize_study(logs, choice, per_member)
    summary["motion_source"] = motion_source
    summary["joint_angles"] = "truth (oracle: /groundtruth/joint_states, no backlash correction)" if joint_truth \
        else "measured (shaft angles, backlash-corrected)"
    return summary


def summarize_study(logs: Sequence[FamilyLog], choice: dict[str, Any], per_member: dict[str, Any]) -> dict[str, Any]:
    """The benchmark's JSON: the choice, per held-out member its figures and checks, the misses."""
    failed = {n: [k for k, v in d["checks"].items() if not v] for n, d in per_member.items()}
    mains = [d["observer"] for d in per_member.values()]
    summary: dict[str, Any] = {
        "study": "leave-out", "train": [m.name for m in logs if m.train], "held_out": list(per_member),
        "members": {m.name: m.description for m in logs},
        "choice": {k: {"members": v["members"], "chosen": v["chosen"]} for k, v in choice.items()},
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
