"""Advance per cycle, sand loss and cost of transport against the synthetic logs' ground truth.

    python benchmarks/locomotion_accuracy.py [--campaign DIR [--variant DIR ...]] [--jobs 2] [--keep DIR]

Without ``--campaign`` it first generates the campaign of the issue-10 closing note (about 40
minutes on 2 cores): ``generate --campaign paper --repeats 3 --duration 22 --still-s 1
--friction-asymmetry 0.4 0.6 --images png --seed 10``, and as its variant the first repeat of
every cell on the same seeds with ``--duration 25.3 --still-s 3 --ramp-s 4``.

Every trial of the campaign (a folder ``cobra-twin generate`` wrote) is analysed as
``cobra-twin analyze`` does it; the truth is measured over the same cycles from
``/groundtruth/com`` and ``/groundtruth/joint_states`` (``pipeline.truth_scoring``).
Targets (issue 10): per trial, advance per cycle within 3 % of the centre-of-mass truth from
both head sources (motion capture where present, the robot's own estimate); per gait and
frequency, the sand loss within 2 points of the truth's, and on the right side of every
other pair's loss where the truth separates them by more than the intervals; mechanical cost
of transport within 10 % of the value from the true joint torques and speeds. With
``--variant`` campaigns (the same trials with a longer still start, a doubled ramp, or cut
mid-cycle), each matching trial's figures must agree within 1 %.

The last line printed is one JSON object with the figures beside their targets.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from cobra_twin.ingest import find_trials, open_trial
from cobra_twin.locomotion import TrialCycles, compare_terrains
from cobra_twin.pipeline import AnalysisConfig, analyze_trial, trial_cycles
from cobra_twin.pipeline.truth_scoring import locomotion_truth

TARGET_ADVANCE_PCT = 3.0
TARGET_LOSS_PP = 2.0
TARGET_COT_PCT = 10.0
TARGET_VARIANT_PCT = 1.0


def _pct(measured: float, truth: float) -> float:
    return 100.0 * (measured - truth) / truth


def score_trial(path: str, sensors: tuple[str, ...]) -> dict[str, Any]:
    """One trial: the analysis's figures per head source and the truth over the same cycles."""
    a = analyze_trial(path, AnalysisConfig(sensors=sensors))
    trial = open_trial(path)
    out: dict[str, Any] = {"trial_id": a.trial_id, "gait": a.gait, "terrain": a.terrain,
                           "freq_hz": float(a.metadata.get("freq_hz", "nan")), "pose_source": a.pose_source,
                           "degraded": a.verdict.degraded, "reasons": list(a.verdict.reasons), "sources": {}}
    for source, loc in a.by_source.items():
        truth = locomotion_truth(trial, a.runs[source], loc)
        if truth is None:
            raise SystemExit(f"{path}: no /groundtruth/com; generate the campaign with the current generator")
        s = loc.summary
        out["sources"][source] = {
            "n_cycles": s.n_cycles, "advance_m": s.advance_per_cycle_m, "truth_advance_m": truth.advance_per_cycle_m,
            "advance_err_pct": _pct(s.advance_per_cycle_m, truth.advance_per_cycle_m),
            "head_advance_m": s.head_advance_per_cycle_m, "heading_change_deg": s.heading_change_per_cycle_deg,
            "cot_mech": s.cot_mech_j_per_kg_m, "truth_cot_mech": truth.cot_mech_j_per_kg_m,
            "cot_mech_err_pct": (_pct(s.cot_mech_j_per_kg_m, truth.cot_mech_j_per_kg_m)
                                 if s.cot_mech_j_per_kg_m and truth.cot_mech_j_per_kg_m else None),
            "cot_elec": s.cot_elec_j_per_kg_m}
        if source == a.pose_source:
            tc = trial_cycles(a)
            out["cycles"] = tc
            out["truth_cycles"] = TrialCycles(a.trial_id, a.gait, a.terrain, out["freq_hz"], truth.advance_m,
                                              np.full(truth.advance_m.size, np.nan),
                                              truth.mech_energy_j if truth.mech_energy_j is not None
                                              else np.full(truth.advance_m.size, np.nan), s.mass_kg)
    return out


def score_campaign(folder: Path, sensors: tuple[str, ...], jobs: int) -> list[dict[str, Any]]:
    refs = find_trials([folder])
    print(f"{folder}: {len(refs)} trials, {jobs} worker(s)", file=sys.stderr)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(score_trial, str(r.path), sensors) for r in refs]
        rows = []
        for k, f in enumerate(futures, 1):
            rows.append(f.result())
            print(f"  [{k}/{len(refs)}] {rows[-1]['trial_id']}", file=sys.stderr, flush=True)
    return rows


def print_trials(rows: list[dict[str, Any]]) -> None:
    print(f"{'trial':<34} {'source':<8} {'n':>2} {'truth m':>8} {'meas m':>8} {'err %':>6} {'head m':>7} "
          f"{'turn deg':>8} {'CoT_mech':>8} {'true':>6} {'err %':>6}")
    for r in rows:
        for src, s in r["sources"].items():
            cot_err = s["cot_mech_err_pct"]
            print(f"{r['trial_id']:<34} {src:<8} {s['n_cycles']:>2} {s['truth_advance_m']:>8.4f} {s['advance_m']:>8.4f} "
                  f"{s['advance_err_pct']:>+6.2f} {s['head_advance_m']:>7.3f} {s['heading_change_deg']:>+8.1f} "
                  f"{s['cot_mech'] or math.nan:>8.2f} {s['truth_cot_mech'] or math.nan:>6.2f} "
                  f"{cot_err if cot_err is not None else math.nan:>+6.1f}")


def losses(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    measured = {(c.gait, c.freq_hz): c for c in compare_terrains([r["cycles"] for r in rows if r.get("cycles")])}
    truth = {(c.gait, c.freq_hz): c for c in compare_terrains([r["truth_cycles"] for r in rows if r.get("cycles")])}
    out = []
    for key in sorted(measured):
        m, t = measured[key], truth[key]
        out.append({"gait": key[0], "freq_hz": key[1], "loss_pct": 100 * m.loss_fraction,
                    "loss_ci_pct": [100 * m.loss_ci[0], 100 * m.loss_ci[1]], "truth_loss_pct": 100 * t.loss_fraction,
                    "err_pp": 100 * (m.loss_fraction - t.loss_fraction), "n_trials": m.n_trials})
    return out


def ranking(loss_rows: list[dict[str, Any]]) -> tuple[int, int, list[str]]:
    """Pairs the truth separates by more than the intervals, and how many the measurement orders right."""
    checked, right, wrong = 0, 0, []
    for a, b in itertools.combinations(loss_rows, 2):
        half = 0.5 * ((a["loss_ci_pct"][1] - a["loss_ci_pct"][0]) + (b["loss_ci_pct"][1] - b["loss_ci_pct"][0]))
        d_truth = a["truth_loss_pct"] - b["truth_loss_pct"]
        if abs(d_truth) <= half:
            continue
        checked += 1
        if np.sign(a["loss_pct"] - b["loss_pct"]) == np.sign(d_truth):
            right += 1
        else:
            wrong.append(f"{a['gait']}@{a['freq_hz']:g} vs {b['gait']}@{b['freq_hz']:g}")
    return checked, right, wrong


def variant_diffs(base: list[dict[str, Any]], variant: list[dict[str, Any]]) -> list[tuple[str, str, float, float]]:
    """(trial, figure, base value, variant value) of each matching trial's headline advance and CoT."""
    by_id = {r["trial_id"]: r for r in base}
    out = []
    for r in variant:
        b = by_id.get(r["trial_id"])
        if b is None:
            continue
        s, sb = r["sources"][r["pose_source"]], b["sources"][b["pose_source"]]
        out.append((r["trial_id"], f"advance ({r['pose_source']})", sb["advance_m"], s["advance_m"]))
        out.append((r["trial_id"], "truth advance", sb["truth_advance_m"], s["truth_advance_m"]))
        if s["cot_mech"] and sb["cot_mech"]:
            out.append((r["trial_id"], "CoT_mech", sb["cot_mech"], s["cot_mech"]))
    return out


def generate_default(root: Path) -> tuple[Path, Path]:
    """The closing note's campaign and its variant (see the module docstring) under ``root``."""
    from dataclasses import replace

    from cobra_twin.datasets.campaign import CampaignOptions, campaign_trials, generate_trials

    base = CampaignOptions(duration_s=22.0, repeats=3, seed=10, image_format="png", friction_asymmetry=(0.4, 0.6),
                           still_s=1.0)
    variant = replace(base, duration_s=25.3, still_s=3.0, ramp_s=4.0)
    out = []
    for name, opts, keep in (("base", base, None), ("variant", variant, "_r01")):
        trials = [t for t in campaign_trials("paper", opts) if keep is None or t.name.endswith(keep)]
        print(f"generating {len(trials)} trials into {root / name}", file=sys.stderr, flush=True)
        generate_trials("paper", trials, root / name, opts)
        out.append(root / name)
    return out[0], out[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--campaign", type=Path, default=None, help="a generated campaign (default: generate one)")
    ap.add_argument("--keep", type=Path, default=None, help="where a generated campaign is kept (default: a temporary folder)")
    ap.add_argument("--variant", type=Path, action="append", default=[],
                    help="a campaign of the same trials with another still start, ramp or length")
    ap.add_argument("--sensors", default="imu,vo")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--save", type=Path, default=None, help="write the per-trial rows as JSON here")
    args = ap.parse_args(argv)
    sensors = tuple(args.sensors.split(","))
    t0 = time.perf_counter()
    if args.campaign is None:
        import tempfile

        root = args.keep or Path(tempfile.mkdtemp(prefix="cobra-locomotion-"))
        args.campaign, generated_variant = generate_default(root)
        args.variant = [generated_variant, *args.variant]
    rows = score_campaign(args.campaign, sensors, args.jobs)
    if args.save is not None:
        args.save.write_text(json.dumps([{k: v for k, v in r.items() if "cycles" not in k} for r in rows], indent=1))
    print_trials(rows)
    loss_rows = losses(rows)
    print()
    for r in loss_rows:
        print(f"{r['gait']} at {r['freq_hz']:g} Hz: sand loss {r['loss_pct']:.1f}% (95% CI {r['loss_ci_pct'][0]:.1f} "
              f"to {r['loss_ci_pct'][1]:.1f}), truth {r['truth_loss_pct']:.1f}%: {r['err_pp']:+.2f} points")
    checked, right, wrong = ranking(loss_rows)
    print(f"ranking: {right} of {checked} separated pairs ordered as the truth orders them {wrong or ''}")
    errs: dict[str, list[float]] = {}
    cot_errs = []
    for r in rows:
        for src, s in r["sources"].items():
            errs.setdefault(src, []).append(abs(s["advance_err_pct"]))
            if s["cot_mech_err_pct"] is not None:
                cot_errs.append(abs(s["cot_mech_err_pct"]))
    variants = {}
    for v in args.variant:
        vrows = score_campaign(v, sensors, args.jobs)
        pairs = variant_diffs(rows, vrows)
        for trial_id, fig, a, b in pairs:
            print(f"  {trial_id:<24} {fig:<20} base {a:.4f} variant {b:.4f} ({_pct(b, a):+.2f}%)")
        measured = [abs(_pct(b, a)) for _, fig, a, b in pairs if fig != "truth advance"]
        truth = [abs(_pct(b, a)) for _, fig, a, b in pairs if fig == "truth advance"]
        variants[v.name] = max(measured) if measured else None
        variants[f"{v.name}_truth"] = max(truth) if truth else None
        print(f"variant {v}: {len(measured)} figures compared, largest difference {variants[v.name]:.2f}% "
              f"(the truth itself moved by up to {variants[f'{v.name}_truth']:.2f}%)")
    figures = {
        "n_trials": len(rows), "n_degraded": sum(r["degraded"] for r in rows),
        **{f"advance_err_max_pct_{k}": max(v) for k, v in errs.items()},
        "target_advance_err_pct": TARGET_ADVANCE_PCT,
        "loss_err_max_pp": max(abs(r["err_pp"]) for r in loss_rows) if loss_rows else None,
        "target_loss_err_pp": TARGET_LOSS_PP,
        "ranking_pairs_checked": checked, "ranking_pairs_right": right,
        "cot_mech_err_max_pct": max(cot_errs) if cot_errs else None, "target_cot_err_pct": TARGET_COT_PCT,
        **{f"variant_max_diff_pct_{k}": v for k, v in variants.items()}, "target_variant_pct": TARGET_VARIANT_PCT,
        "wall_s": time.perf_counter() - t0,
    }
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
