"""Contact inference on the synthetic campaign, rigid and sand apart (issue 6, "Must show").

For every log with ``/groundtruth/contacts`` under ``--campaign DIR`` (without it: the
paper campaign {gait1, gait2} x {rigid, sand} x {0.2, 0.3, 0.4 Hz}, ``--duration`` s, no
images, generated here into a temporary folder), each detector (observer,
inverse-dynamics, quasi-static, and the naive |torque| threshold baseline) is run on what
the log measures (joint states + head IMU, and the terrain its metadata names: the
residual detectors decode force and kinematic gap together with that ground's constants)
and scored against the truth:

- per-link contact-state F1 (pooled over links and samples), target >= 0.85;
- onset F1 with a +-50 ms tolerance, target >= 0.85; median onset latency <= 30 ms;
- the residual method (observer) must beat the baseline in every (terrain, figure) cell;
- normal-force RMSE and correlation per terrain; duty factor within 0.05 of truth per trial;
- beside these raw per-sample figures (the truth's own contact flags), the stance phases as gait
  analysis counts them (issue 12; ``score_stance``: force above 2 % of the weight, gaps under
  30 ms merged, episodes under 100 ms dropped): state F1, onset F1 within 5 % of the period and
  the duty error (``stance_*`` keys; reported, not held to the issue-6 targets);
- speed: detection alone (ingest excluded) >= 10x real time for 11 joints at 100 Hz, on one
  core (``rtf``: process CPU time; ``rtf_wall``: wall clock, stretched by other jobs).

The first ``--skip`` seconds of each trial (settling from the start pose) are not scored.
Run: ``.venv/bin/python benchmarks/contact_accuracy.py [--campaign DIR]``. The last line is
one JSON object. Speeds measured on a shared 2-core machine are noisy.

``--leave-out`` (issue 12): the robustness study on the family of hardware stand-ins and
grounds of :mod:`cobra_twin.datasets.standin_family` (logs cached in ``--cache``). The
residual detector's gap-fusion constants (gap mid-point, scale, switch cost, the force
term's mid-point as a share of the robot's weight or from the noise alone, a cap on the gap's
evidence (with ``--play-sigma`` also whether the gap's evidence is weighed down where the gear
play leaves it uncertain, ``estimation/contacts/play_gap.py``;
by default (``--no-play-fit`` without) also the link angles refitted to the contact constraint at a
gap scatter, ``estimation/contacts/play_fit.py``, each with a guard, ``play_fit_guard.py``), per kind of ground; on sand also the mid-point as a fraction of the trial's own
stance depth, see ``estimation/contacts/depth.py``), then the still start's hold (the share of
the gear play a shaft turns before the links move, see ``estimation/contacts/still.py``) are
chosen by a grid search on the training members of a fold, and
every figure is measured on the other members only: stance as gait analysis counts it
(force above 1/2/5 % of the weight, gaps < 30 ms merged, episodes < 100 ms dropped), onset
and lift-off F1 within 50 / 100 ms and 5 % of the gait period, duty error, the raw
per-sample figures beside them, the lift-off at the end of the still start, and the same for
the |torque| threshold baseline. ``--protocol leave-one-out`` (the default; cross-validation):
one fold per member, scored with constants chosen on every OTHER member of its kind of ground
(rigid incl. the ripples, or sand), so all 11 members get a held-out score and every choice
rests on 4-5 members, not one (see ``estimation/contacts/score_study.py`` for why this is the
protocol the issue's figures are read from); ``--protocol single-train``: every constant chosen
on one training member per kind (``standin_family.TRAIN``), the other 9 scored. The choice of
every fold (constants, training objectives) is in the output, with how many folds chose the
same constants (``stability``), the choice on all members (``choice_on_all``) and the study's
CPU time (``cpu_s``).
Beside each held-out member's figures: where its onsets are missed (``onset_diagnosis``: matched
within 5 % of the period, timing errors within twice that, split and spurious estimated
episodes, true episodes merged or missed, the truth's short swings), how far they sit from the
truth's (``onset_offsets``: signed offsets matched within half a period, their median, quartiles
and spread per link, see ``estimation/contacts/score_offsets.py``) and the truth's own
ceiling (``definition_ceiling``: onset F1 of the truth at 1 % of the weight against 2 % / 5 %).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

METHODS = ("observer", "inverse-dynamics", "quasi-static", "threshold")
#: the campaign path's stance phases (gait analysis, issue 12) at this fraction of the weight
CAMPAIGN_STANCE_FRACTION = 0.02
MAIN = "observer"
BASELINE = "threshold"
TARGETS = {"state_f1": 0.85, "onset_f1": 0.85, "median_onset_latency_ms": 30.0,
           "duty_error": 0.05, "rtf": 10.0}


def _generate(out: Path, duration_s: float) -> Path:
    from cobra_twin.datasets.campaign import CampaignOptions, campaign_trials, generate_trials

    options = CampaignOptions(duration_s=duration_s, images=False)
    trials = campaign_trials("paper", options)
    print(f"generating {len(trials)} trials of {duration_s:.0f} s into {out}", file=sys.stderr)
    generate_trials("paper", trials, out, options,
                    on_trial=lambda k, n, tid: print(f"  {k + 1}/{n} {tid}", file=sys.stderr))
    return out


def _logs(campaign: Path) -> list[Path]:
    found = sorted(campaign.rglob("*.mcap")) + sorted(campaign.rglob("*.bag"))
    found += sorted(p.parent for p in campaign.rglob("metadata.yaml"))
    return found


def evaluate_log(path: Path, skip_s: float, backlash_deg: float = 5.0,
                 fusions: dict[str, Any] | None = None, play_fit: dict[str, float] | None = None,
                 junction_m: float | None = None) -> list[dict[str, Any]]:
    """Every detector on one log; one row per detector (or one error row). ``fusions``: per
    kind of ground the residual detectors' gap fusion (``events.GapFusion``) in place of the
    built-in one (``--constants-from``); ``play_fit``: the residual detectors' play-fit
    parameters (``play_fit_gap_m``, ``play_fit_guard``; ``--shipped-play-fit`` and
    ``--shipped-play-fit-guard`` on the campaign); ``junction_m``: on rigid ground the junction
    model's margin (m; ``--shipped-junction``; None: off)."""
    from cobra_twin.errors import CobraTwinError
    from cobra_twin.estimation.contacts.detect import ground_kind, make_detector, shipped_junction
    from cobra_twin.estimation.contacts.dynamics import ChainModel
    from cobra_twin.estimation.contacts.inputs import motion_from_trial
    from cobra_twin.estimation.contacts.score import score_trial, truth_from_trial
    from cobra_twin.estimation.contacts.score_stance import score_stance
    from cobra_twin.ingest import open_trial
    from cobra_twin.model.spec import COBRA

    t0 = time.perf_counter()
    try:
        trial = open_trial(path)
        motion = motion_from_trial(trial, COBRA.n_joints)
    except CobraTwinError as err:
        return [{"log": path.name, "error": str(err)}]
    ingest_s = time.perf_counter() - t0
    if "groundtruth_contacts" not in trial.roles:
        return [{"log": path.name, "error": "no /groundtruth/contacts"}]
    model = ChainModel.from_spec(COBRA)
    freq = float(trial.metadata.get("freq_hz", "nan"))
    period = 1.0 / freq if np.isfinite(freq) and freq > 0 else None
    rows = []
    for method in METHODS:
        t1, c1 = time.perf_counter(), time.process_time()
        params = {} if method == BASELINE else {
            "backlash_rad": math.radians(backlash_deg) if backlash_deg > 0 else None,
            # the terrain from the log's metadata, as an analyst knows it (never from truth)
            "ground": ground_kind(trial.metadata)}
        ground = ground_kind(trial.metadata)
        if method != BASELINE and fusions and ground in fusions:
            params["fusion"] = fusions[ground]
        if method != BASELINE and play_fit:
            params.update(play_fit)
        if method != BASELINE:
            params.update(shipped_junction(ground, junction_m))
        est = make_detector(method, model, **params).detect(motion, period)
        detect_s, detect_cpu_s = time.perf_counter() - t1, time.process_time() - c1
        sc = score_trial(trial, est, t_from_s=skip_s)
        if sc is None:  # pragma: no cover - the truth role was checked above
            return [{"log": path.name, "error": "no /groundtruth/contacts"}]
        # the stance phases as gait analysis counts them (issue 12), beside the raw figures
        st = score_stance(est.state, est.t_s, truth_from_trial(trial, COBRA.n_modules), COBRA.total_mass_kg,
                          period, t_from_s=skip_s, fractions=(CAMPAIGN_STANCE_FRACTION,))[0]
        row = {"log": path.name, "terrain": trial.metadata.get("terrain", "?"),
               "gait": trial.metadata.get("gait", "?"), "freq_hz": freq, "method": method,
               "duration_s": motion.duration_s, "detect_s": detect_s, "ingest_s": ingest_s,
               "detect_cpu_s": detect_cpu_s, "rtf": motion.duration_s / detect_s,
               "rtf_cpu": motion.duration_s / max(detect_cpu_s, 1e-9), **sc.to_dict(),
               "stance_state_f1": st.state_f1, "stance_onset_f1_5pct": st.onset_f1.get("5pct", float("nan")),
               "stance_duty_error": st.duty_error}
        rows.append(row)
        print(f"{path.name:28s} {method:17s} F1 {sc.state_f1:.3f} onset F1 {sc.onset_f1:.3f} "
              f"lat {1000 * sc.median_onset_latency_s:5.0f} ms rmse {sc.force_rmse_n:5.1f} N "
              f"duty {sc.duty_est:.3f}/{sc.duty_true:.3f} rtf {row['rtf']:.1f} (cpu {row['rtf_cpu']:.1f}) | "
              f"stance {100 * CAMPAIGN_STANCE_FRACTION:g} %: F1 {st.state_f1:.3f} onset F1 5 % {st.onset_f1.get('5pct', float('nan')):.2f} "
              f"duty {st.duty_est:.3f}/{st.duty_true:.3f}",
              file=sys.stderr)
    return rows


def _cell(rows: list[dict[str, Any]]) -> dict[str, float]:
    def mean(key: str) -> float:
        vals = [r[key] for r in rows if np.isfinite(r[key])]
        return float(np.mean(vals)) if vals else float("nan")

    lat = [r["median_onset_latency_s"] for r in rows if np.isfinite(r["median_onset_latency_s"])]
    n_true = sum(r["n_onsets_true"] for r in rows)
    n_est = sum(r["n_onsets_est"] for r in rows)
    matched = sum(r["onset_recall"] * r["n_onsets_true"] for r in rows)
    prec = matched / n_est if n_est else 1.0
    rec = matched / n_true if n_true else 1.0
    return {
        "trials": len(rows),
        "state_f1": mean("state_f1"), "state_f1_min": float(min(r["state_f1"] for r in rows)),
        "onset_f1": 0.0 if prec + rec == 0 else 2 * prec * rec / (prec + rec),
        "median_onset_latency_ms": 1000.0 * float(np.median(lat)) if lat else float("nan"),
        "force_rmse_n": mean("force_rmse_n"), "force_corr": mean("force_corr"),
        "duty_error_max": float(max(r["duty_error"] for r in rows)),
        "duty_error_mean": mean("duty_error"),
        "truth_short_episode_fraction": mean("truth_short_episode_fraction"),
        "stance_state_f1": mean("stance_state_f1"), "stance_onset_f1_5pct": mean("stance_onset_f1_5pct"),
        "stance_duty_error_max": float(max(r["stance_duty_error"] for r in rows)),
        "rtf_min": float(min(r["rtf"] for r in rows)),
        "rtf_cpu_min": float(min(r["rtf_cpu"] for r in rows)),
    }


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if "error" not in r]
    cells: dict[str, dict[str, Any]] = {}
    for terrain in sorted({r["terrain"] for r in ok}):
        cells[terrain] = {m: _cell([r for r in ok if r["terrain"] == terrain and r["method"] == m])
                          for m in METHODS if any(r["method"] == m and r["terrain"] == terrain for r in ok)}
    out: dict[str, Any] = {"trials": len({r["log"] for r in ok}), "errors": [r for r in rows if "error" in r]}
    checks: dict[str, bool] = {}
    for terrain, by_method in cells.items():
        main, base = by_method[MAIN], by_method[BASELINE]
        for key in ("state_f1", "onset_f1", "median_onset_latency_ms", "force_rmse_n", "force_corr",
                    "duty_error_max", "truth_short_episode_fraction", "stance_state_f1", "stance_onset_f1_5pct",
                    "stance_duty_error_max"):
            out[f"{terrain}_{key}"] = main[key]
        out[f"{terrain}_baseline_state_f1"] = base["state_f1"]
        out[f"{terrain}_baseline_onset_f1"] = base["onset_f1"]
        for m in METHODS:
            out[f"{terrain}_{m}_state_f1"] = by_method[m]["state_f1"]
            out[f"{terrain}_{m}_onset_f1"] = by_method[m]["onset_f1"]
        checks[f"{terrain}_state_f1"] = main["state_f1"] >= TARGETS["state_f1"]
        checks[f"{terrain}_onset_f1"] = main["onset_f1"] >= TARGETS["onset_f1"]
        checks[f"{terrain}_latency"] = abs(main["median_onset_latency_ms"]) <= TARGETS["median_onset_latency_ms"]
        checks[f"{terrain}_duty"] = main["duty_error_max"] <= TARGETS["duty_error"]
        checks[f"{terrain}_beats_baseline"] = (main["state_f1"] > base["state_f1"]
                                               and main["onset_f1"] > base["onset_f1"]
                                               and main["duty_error_max"] < base["duty_error_max"])
    # "on one core": CPU time of this (single-threaded) process; wall time beside it, as
    # the shared machine's other jobs stretch it
    rtf = min(c[MAIN]["rtf_cpu_min"] for c in cells.values()) if cells else float("nan")
    rtf_wall = min(c[MAIN]["rtf_min"] for c in cells.values()) if cells else float("nan")
    checks["rtf"] = rtf >= TARGETS["rtf"]
    out.update({"rtf": rtf, "rtf_wall": rtf_wall, "rtf_target": TARGETS["rtf"], "state_f1_target": TARGETS["state_f1"],
                "onset_f1_target": TARGETS["onset_f1"],
                "median_onset_latency_ms_target": TARGETS["median_onset_latency_ms"],
                "duty_error_target": TARGETS["duty_error"], "checks": checks,
                "pass": bool(checks) and all(checks.values()), "cells": cells})
    return out





def family_logs(cache: Path) -> list[Any]:
    """The family's logs (generated into ``cache`` on first use) as the study takes them."""
    from cobra_twin.datasets.standin_family import STILL_S, TRAIN, family, member_log
    from cobra_twin.estimation.contacts.score_family import FamilyLog

    out = []
    for m in family():
        t0 = time.perf_counter()
        log = member_log(m, cache)
        print(f"{m.name}: {log} ({time.perf_counter() - t0:.1f} s)", file=sys.stderr)
        out.append(FamilyLog(m.name, m.ground, m.freq_hz, STILL_S, m.name in TRAIN, log, m.describe()))
    return out


def sand_study_main(argv: list[str] | None, doc: str, study: Any) -> int:
    """The command of a study over the family's sand members (``sand_surface_study.py``,
    ``sand_depth_study.py``): ``study(runs, protocol)`` gives its JSON-able result, printed
    on the last stdout line with the reading's and the whole CPU time beside the study's."""
    from cobra_twin.estimation.contacts import score_family as sf
    from cobra_twin.estimation.contacts.score_folds import PROTOCOLS

    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family")
    ap.add_argument("--protocol", choices=PROTOCOLS, default="leave-one-out",
                    help="each sand member scored with constants chosen on the other four (the default), or all "
                         "on the training member (standin_family.TRAIN)")
    args = ap.parse_args(argv)
    t0, c0 = time.perf_counter(), time.process_time()
    runs = [sf.read_member(m) for m in family_logs(args.cache) if m.ground == "sand"]
    c_read = time.process_time()
    out = study(runs, args.protocol)
    out["cpu_s"].update({"read_s": c_read - c0, "total_s": time.process_time() - c0})
    out["wall_s"] = time.perf_counter() - t0
    print(json.dumps(out, default=float))
    return 0


def constants_from(path: Path) -> dict[str, Any]:
    """The gap fusions per kind of ground that a ``--leave-out`` run's JSON (its last line)
    chose on all members (``choice_on_all``; leave-one-out only)."""
    from cobra_twin.estimation.contacts.score_family import fusion_of

    lines = path.read_text(encoding="utf-8").strip().splitlines()
    choice = json.loads(lines[-1]).get("choice_on_all") if lines else None
    if not choice:
        raise SystemExit(f"{path}: no choice_on_all in its last line; give the JSON of a --leave-out run "
                         "(leave-one-out protocol)")
    return {kind: fusion_of(c["chosen"]) for kind, c in choice.items()}


def leave_out_study(logs: list[Any], rows: Path | None, motion: str, joint_truth: bool = False,
                    protocol: str = "leave-one-out", rigid_calibration: bool = False,
                    shipped_blend: str | None = None, play_sigma: bool = False, play_fit: bool = True,
                    shipped_play_fit: float | None = None, play_fit_plane: str = "level",
                    play_fit_guard: bool = True, shipped_play_fit_guard: float | None = None,
                    junction: bool = True, shipped_junction: float | None = None) -> dict[str, Any]:
    from cobra_twin.estimation.contacts.score_study import leave_out_study as study
    from cobra_twin.estimation.contacts.still import PLAY_BLEND_PERIODS

    blend = PLAY_BLEND_PERIODS if shipped_blend is None else hand_over(shipped_blend)
    return study(logs, rows, motion, joint_truth, protocol, rigid_calibration, blend, play_sigma, play_fit,
                 shipped_play_fit, play_fit_plane, play_fit_guard, shipped_play_fit_guard, junction, shipped_junction)


def hand_over(text: str) -> float | None:
    """A play operator's hand-over from the command line: gait periods (``0.5``, ``1/3``) or
    ``none`` (no operator)."""
    if text.strip().lower() == "none":
        return None
    num, _, den = text.partition("/")
    try:
        value = float(num) / (float(den) if den else 1.0)
    except (ValueError, ZeroDivisionError):
        raise SystemExit(f"--shipped-blend-periods {text!r}: give gait periods (0.5, 1/3) or none") from None
    if value < 0:
        raise SystemExit(f"--shipped-blend-periods {text!r}: a hand-over is at least 0 periods")
    return value


def metres_or_none(text: str) -> float | str | None:
    """A play-fit length from the command line: metres (> 0), ``none`` (off) or ``shipped``
    (the value ``analyze`` ships, resolved by :func:`shipped_or`)."""
    word = text.strip().lower()
    if word in ("none", "shipped"):
        return None if word == "none" else "shipped"
    try:
        value = float(word)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give metres (0.005), none or shipped") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r}: a length is > 0 m (none: off)")
    return value


def shipped_or(value: float | str | None, shipped: float) -> float | None:
    """``value`` of :func:`metres_or_none`, with ``shipped`` for the word ``shipped``."""
    return shipped if value == "shipped" else None if value is None else float(value)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--campaign", type=Path, default=None, help="folder of synthetic logs")
    ap.add_argument("--duration", type=float, default=20.0, help="trial length if generating (s)")
    ap.add_argument("--skip", type=float, default=1.0, help="seconds at the start not scored")
    ap.add_argument("--backlash-deg", type=float, default=5.0,
                    help="servo play the residual detectors correct for (deg; 0: none, for a robot "
                         "without play such as --robot nominal)")
    ap.add_argument("--rows", type=Path, default=None, help="also write every row here (JSON)")
    ap.add_argument("--leave-out", action="store_true",
                    help="the robustness study on the stand-in family (constants chosen on the training members of each "
                         "fold, every figure on its held-out members; see --protocol)")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "cobra-twin" / "contact_family",
                    help="folder of the family's logs (generated on first use)")
    ap.add_argument("--motion", choices=("imu", "estimate"), default="imu",
                    help="--leave-out: the head motion from the detector's own filter on the IMU, or from the head "
                         "estimator run on the IMU alone (the family's images are black: no VO, dead reckoning)")
    ap.add_argument("--joint-truth", action="store_true",
                    help="--leave-out, an oracle: the true link angles (/groundtruth/joint_states) in place of the "
                         "measured shaft angles, no backlash correction, constants chosen again on them: how much "
                         "of each miss the joint-angle error behind the gear play makes")
    ap.add_argument("--protocol", choices=("leave-one-out", "single-train"), default="leave-one-out",
                    help="--leave-out: each member scored with constants chosen on every other member of its kind "
                         "of ground (cross-validation, the default), or all on the one training member per kind "
                         "(standin_family.TRAIN), the others scored")
    ap.add_argument("--rigid-calibration", action="store_true",
                    help="--leave-out: every rigid member's force fit reads its joints' compliance and gap level from "
                         "the trial and fits again (estimation/contacts/compliance.py), and the grid offers gap "
                         "mid-points in units of that level; off by default (it scored below the plain fit held out)")
    ap.add_argument("--constants-from", type=Path, default=None,
                    help="campaign mode: the residual detectors decide with the gap-fusion constants a --leave-out "
                         "run chose on all the family's members (its JSON output), in place of the built-in ones: "
                         "how constants chosen on the stand-ins carry to this campaign")
    ap.add_argument("--shipped-blend-periods", default=None, metavar="PERIODS",
                    help="--leave-out: score the shipped detector (the JSON's 'shipped') with this hand-over of the "
                         "still start's play operator (gait periods, e.g. 0.5 or 1/3, or none) in place of the "
                         "built-in still.PLAY_BLEND_PERIODS; the folds choose theirs on their training members")
    ap.add_argument("--play-sigma", action="store_true",
                    help="--leave-out: the grid also offers every fusion with the gap's evidence weighed down where "
                         "the gear play leaves it uncertain (estimation/contacts/play_gap.py); off by default: "
                         "analyze does not ship it (its figures held out and shipped are in play_gap's module doc)")
    ap.add_argument("--play-fit", action=argparse.BooleanOptionalAction, default=True,
                    help="--leave-out: the grid also offers the link angles behind the play refitted to the contact "
                         "constraint (the links a first fit finds loaded put onto the ground plane; "
                         "estimation/contacts/play_fit.py) at each gap scatter of score_family.PLAY_FITS, off first "
                         "(on by default; --no-play-fit: the grid without it)")
    ap.add_argument("--shipped-play-fit", type=metres_or_none, default="shipped", metavar="GAP_M",
                    help="the shipped detector (--leave-out: the JSON's 'shipped'; without: the campaign's residual "
                         "detectors) with the contact constraint's link angles at this gap scatter (m), none (off) "
                         "or shipped (the default: detect.SHIPPED_PLAY_FIT_GAP_M, as analyze runs it)")
    ap.add_argument("--play-fit-guard", action=argparse.BooleanOptionalAction, default=True,
                    help="--leave-out, with --play-fit: the grid also offers each gap scatter with each guard of "
                         "score_family.FIT_GUARDS (back to the first pass where the loaded links lie further off one "
                         "plane through the still start, or where there is no straight still start, in m: "
                         "play_fit_guard.still_misfit, falls_back; on by default)")
    ap.add_argument("--shipped-play-fit-guard", type=metres_or_none, default="shipped", metavar="MISFIT_M",
                    help="that shipped play fit with this guard (m; the still start's misfit, "
                         "estimation/contacts/play_fit_guard.py), none or shipped (the default: "
                         "detect.SHIPPED_PLAY_FIT_GUARD_M)")
    ap.add_argument("--play-fit-plane", choices=("level", "trial", "joint"), default="level",
                    help="--leave-out: the plane of every play fit (--play-fit, --shipped-play-fit): level in the head "
                         "attitude's world frame, or tilted as the trial's loaded links show (trial: play_fit.plane_tilt; "
                         "joint: that tilt fitted with the play offsets)")
    ap.add_argument("--junction", action=argparse.BooleanOptionalAction, default=True,
                    help="--leave-out: the folds also choose the junction model's margin on rigid ground (on a round "
                         "shell only the lower link's point at a joint loaded; estimation/contacts/junction.py) among "
                         "score_family.JUNCTIONS, off first (on by default; --no-junction: the grid without it)")
    ap.add_argument("--shipped-junction", type=metres_or_none, default="shipped", metavar="MARGIN_M",
                    help="the shipped detector's junction model on rigid ground (--leave-out: the JSON's 'shipped'; "
                         "without: the campaign's residual detectors) at this margin (m), none (off) or shipped (the "
                         "default: detect.SHIPPED_JUNCTION_MARGIN_M, as analyze runs it)")
    args = ap.parse_args(argv)
    from cobra_twin.estimation.contacts.detect import (
        SHIPPED_JUNCTION_MARGIN_M,
        SHIPPED_PLAY_FIT_GAP_M,
        SHIPPED_PLAY_FIT_GUARD_M,
    )

    args.shipped_play_fit = shipped_or(args.shipped_play_fit, SHIPPED_PLAY_FIT_GAP_M)
    args.shipped_play_fit_guard = shipped_or(args.shipped_play_fit_guard, SHIPPED_PLAY_FIT_GUARD_M)
    args.shipped_junction = shipped_or(args.shipped_junction, SHIPPED_JUNCTION_MARGIN_M)
    if args.leave_out:
        summary = leave_out_study(family_logs(args.cache), args.rows, args.motion, args.joint_truth, args.protocol,
                                  args.rigid_calibration, args.shipped_blend_periods, args.play_sigma,
                                  args.play_fit, args.shipped_play_fit,
                                  args.play_fit_plane, args.play_fit_guard, args.shipped_play_fit_guard,
                                  args.junction, args.shipped_junction)
        print(json.dumps(summary, default=float))
        return 0
    with tempfile.TemporaryDirectory(prefix="cobra_contacts_bench_") as tmp:
        campaign = args.campaign if args.campaign is not None else _generate(Path(tmp), args.duration)
        logs = _logs(campaign)
        if not logs:
            print(json.dumps({"error": f"no logs under {campaign}", "pass": False}))
            return 1
        fusions = constants_from(args.constants_from) if args.constants_from is not None else None
        play_fit = {k: v for k, v in (("play_fit_gap_m", args.shipped_play_fit),
                                      ("play_fit_guard", args.shipped_play_fit_guard)) if v is not None}
        rows = [row for log in logs
                for row in evaluate_log(log, args.skip, args.backlash_deg, fusions, play_fit, args.shipped_junction)]
    if args.rows is not None:
        args.rows.write_text(json.dumps(rows, indent=1, default=float), encoding="utf-8")
    summary = summarize(rows)
    summary["detector_backlash_deg"] = args.backlash_deg
    summary["gap_fusion"] = {k: vars(v) for k, v in fusions.items()} if fusions else "built-in (events.GAP_FUSION)"
    summary["campaign"] = str(args.campaign) if args.campaign else f"generated paper campaign, {args.duration:.0f} s"
    summary["play_fit"] = play_fit or None
    print(json.dumps(summary, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
