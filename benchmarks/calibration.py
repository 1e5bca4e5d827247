"""Calibration on part of a campaign of the perturbed stand-in, judged on the trials held back.

A campaign's robot is drawn from ``--seed``: its stand-in parameters (mean servo play, housing
stiffness, gear friction, bus delay) are drawn first, then the robot (per-joint spread around
them), then the trials (gait1 / gait2 at 0.4 Hz on rigid ground, motion capture, 10 s, two
whole steady cycles each). ``--n-fit`` trials are fitted (``cobra_twin.replay.calibrate``),
the rest held back. Printed: the gap of the nominal twin and of the calibrated twin on the
held-back trials (mean |advance gap| per cycle, joint torque RMS error; the target: both at
most half), each fitted parameter beside its start and the value the trials were generated
with (the robot's mean over joints), and the fit's wall time on ``--workers`` processes.

    python benchmarks/calibration.py --seed 3 --n-fit 8 --n-holdout 4 --max-evals 60
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np


def draw_stand_in(seed: int) -> dict[str, float]:
    """The campaign's stand-in parameters (HardwareConfig fields), drawn from its seed."""
    rng = np.random.default_rng([seed, 7])
    centre = float(rng.uniform(3.0, 8.0))
    return {"backlash_min_deg": centre - 2.0, "backlash_max_deg": centre + 2.0,
            "compliance_nm_per_rad": float(rng.uniform(80.0, 300.0)), "coulomb_nm": float(rng.uniform(0.08, 0.3)),
            "lag_s": float(rng.uniform(0.004, 0.016))}


def _generate(args: tuple[int, int, dict[str, float], str, float]) -> str:
    from cobra_twin.datasets.bag_export import write_trial
    from cobra_twin.datasets.hardware import HardwareConfig
    from cobra_twin.datasets.trial import TrialConfig, generate_trial

    k, seed, hw, out, duration = args
    cfg = TrialConfig(gait=("gait1", "gait2")[k % 2], terrain="rigid", freq_hz=0.4, duration_s=duration,
                      seed=1000 * seed + k, images=False, hardware=HardwareConfig(seed=seed, **hw),
                      trial_id=f"cal_s{seed}_t{k:02d}")
    return str(write_trial(generate_trial(cfg).recording, Path(out) / f"{cfg.trial_id}.mcap", "mcap"))


def truth_values(seed: int, hw: dict[str, float]) -> dict[str, float]:
    """The generating values on the profile's scale: the robot's mean over joints (and links).

    ``lag_s``: the stand-in's whole goal delay, which the profile's one delay lumps: the bus
    delay, the goal filter's time constant and half the bus's zero-order hold period.
    """
    from cobra_twin.datasets.hardware import HardwareConfig, draw_hardware

    cfg = HardwareConfig(seed=seed, **hw)
    d = draw_hardware(cfg)
    return {"backlash_deg": float(np.degrees(d.backlash_rad).mean()),
            "coulomb_nm": float(d.coulomb_nm.mean()), "compliance_nm_per_rad": float(d.stiffness_nm_per_rad.mean()),
            "lag_s": cfg.lag_s + cfg.lag_tau_s + 0.5 / cfg.command_rate_hz, "rigid_mu": 0.5 * float(d.ground_mu_factor.mean())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--n-fit", type=int, default=8)
    ap.add_argument("--n-holdout", type=int, default=4)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--max-evals", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)

    from cobra_twin.pipeline.replay_stage import open_case
    from cobra_twin.replay.calibrate import FITTED, CalibrationConfig, calibrate

    hw = draw_stand_in(args.seed)
    print(f"campaign seed {args.seed}: stand-in {json.dumps(hw)}", flush=True)
    n = args.n_fit + args.n_holdout
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="cobra_cal_") as tmp:
        with ProcessPoolExecutor(args.workers) as pool:
            paths = list(pool.map(_generate, [(k, args.seed, hw, tmp, args.duration) for k in range(n)]))
        cases = [open_case(p, contacts=False)[0] for p in paths]
    t_gen = time.perf_counter() - t0
    print(f"{n} trials generated and read in {t_gen:.0f} s", flush=True)
    fit, hold = cases[:args.n_fit], cases[args.n_fit:]
    cal = calibrate(fit, hold, config=CalibrationConfig(max_evals=args.max_evals, workers=args.workers))
    truth = truth_values(args.seed, hw)
    rows = []
    for p in cal.params:
        if not p.fitted:
            continue
        start, t = p.start, truth.get(p.name, math.nan)
        spec = next(s for s in FITTED if s.name == p.name)
        # moved: by more than 1 % of its search range, and closer to the generating value
        moved = abs(spec.coord(p.value) - spec.coord(start)) > 0.01
        toward = (moved and abs(p.value - t) < abs(start - t)) if math.isfinite(t) else None
        rows.append({"name": p.name, "start": start, "fitted": p.value, "std": p.std, "truth": t,
                     "identifiable": p.identifiable, "moved_toward_truth": toward})
        print(f"  {p.name:24s} start {start:9.4g}  fitted {p.value:9.4g} +- {p.std if p.std is not None else math.nan:.3g}"
              f"  truth {t:9.4g}  toward truth: {toward}  identifiable: {p.identifiable}")
    for p in cal.params:
        if not p.fitted:
            print(f"  {p.name:24s} held at {p.value:.4g}: sensitivity {p.sensitivity:.3g}, "
                  f"explained by the fitted ones {p.collinearity if p.collinearity is not None else math.nan:.2f}")
    hb, ha = cal.holdout_before, cal.holdout_after
    adv_ratio = ha["mean_abs_advance_gap"] / hb["mean_abs_advance_gap"]
    tau_ratio = ha["mean_tau_rms_nm"] / hb["mean_tau_rms_nm"]
    print(f"held-out ({len(hold)} trials): |advance gap| {100 * hb['mean_abs_advance_gap']:.1f}% -> "
          f"{100 * ha['mean_abs_advance_gap']:.1f}% (x{adv_ratio:.2f}); torque RMS {hb['mean_tau_rms_nm']:.2f} -> "
          f"{ha['mean_tau_rms_nm']:.2f} N m (x{tau_ratio:.2f}); heading drift "
          f"{hb['mean_abs_heading_drift_deg']:.1f} -> {ha['mean_abs_heading_drift_deg']:.1f} deg/cycle; joints "
          f"{hb['mean_joint_rms_deg']:.2f} -> {ha['mean_joint_rms_deg']:.2f} deg")
    print(f"fit: {cal.n_evals} profile evaluations x {len(fit)} trials in {cal.wall_s:.0f} s on {cal.workers} workers "
          f"({cal.workers_cpu_s:.0f} CPU s in the workers: {cal.workers_cpu_s / cal.workers:.0f} s on {cal.workers} idle cores)")
    result: dict[str, Any] = {
        "seed": args.seed, "stand_in": hw, "n_fit": len(fit), "n_holdout": len(hold), "duration_s": args.duration,
        "holdout_abs_advance_gap_before": hb["mean_abs_advance_gap"], "holdout_abs_advance_gap_after": ha["mean_abs_advance_gap"],
        "advance_gap_ratio": adv_ratio, "holdout_tau_rms_nm_before": hb["mean_tau_rms_nm"],
        "holdout_tau_rms_nm_after": ha["mean_tau_rms_nm"], "tau_rms_ratio": tau_ratio, "target_ratio": 0.5,
        "halved": bool(adv_ratio <= 0.5 and tau_ratio <= 0.5), "params": rows,
        "n_moved_toward_truth": sum(1 for r in rows if r["moved_toward_truth"]),
        "n_evals": cal.n_evals, "fit_wall_s": cal.wall_s, "fit_workers_cpu_s": cal.workers_cpu_s,
        "fit_wall_s_on_idle_cores": cal.workers_cpu_s / cal.workers, "workers": cal.workers, "generate_wall_s": t_gen,
        "target_fit_wall_s_12_trials": 1800.0}
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
