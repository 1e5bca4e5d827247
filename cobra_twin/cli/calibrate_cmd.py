"""``cobra-twin calibrate TRIALS... --out profile.yaml``: fit the twin's ground and servo to trials."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from cobra_twin.cli._options import add_topic_map
from cobra_twin.errors import ConfigError

_HELP = """\
Fit the twin to the hardware: the ground and servo parameters that minimise the replay gap
(advance per cycle, slip, heading drift, joint torque and joint angles together) over the
trials given, by scipy's derivative-free Powell search, the replays run in parallel
(--workers processes). Fitted: servo play, gear friction, housing compliance and bus delay
(one value for all joints), and the ground's friction (rigid) or the sand's RFT factor and
friction (sand). Probed at the optimum but held: contact stiffness and damping, PID gains,
viscous gear friction, goal filter; each parameter's standard deviation and whether the
trials identify it are reported.

Every --holdout-every'th trial (default 3rd) is held back: the command reports the gap of
the nominal twin and of the fitted twin on them (and on the fitted trials). Writes the
profile (named, versioned YAML; pass it to `cobra-twin replay --terrain-profile FILE`)."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("calibrate", help="fit the twin's ground and servo parameters to trials (replay gap)",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("trials", type=Path, nargs="+", metavar="TRIAL",
                   help="log files, bag folders, folders of trials or a campaign.yaml")
    p.add_argument("--out", type=Path, required=True, metavar="PROFILE.yaml", help="the profile to write")
    p.add_argument("--name", default=None, help="profile name (default: the file's stem)")
    p.add_argument("--version", type=int, default=1, help="profile version (default 1)")
    p.add_argument("--holdout-every", type=int, default=3, metavar="K",
                   help="hold back every K-th trial from the fit to judge it (default 3; 0: none)")
    p.add_argument("--max-evals", type=int, default=80, metavar="N", help="cost evaluations of the search (80)")
    p.add_argument("--workers", type=int, default=2, metavar="N", help="replay processes (default 2)")
    add_topic_map(p)
    p.add_argument("--json", action="store_true", help="print the fit as one JSON object")
    p.set_defaults(func=run)


def _split(items: list[Any], every: int) -> tuple[list[Any], list[Any]]:
    if every <= 0:
        return items, []
    fit = [x for k, x in enumerate(items) if k % every != every - 1]
    hold = [x for k, x in enumerate(items) if k % every == every - 1]
    if not fit:
        raise ConfigError(f"--holdout-every {every} leaves no trial of {len(items)} to fit")
    return fit, hold


def _fmt(v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4g}"


def _print_report(cal: Any, out: Path) -> None:
    print(f"{'parameter':24s} {'start':>9s} {'fitted':>9s} {'std':>9s}  identifiable")
    for p in cal.params:
        if p.fitted:
            print(f"{p.name:24s} {_fmt(p.start):>9s} {_fmt(p.value):>9s} {_fmt(p.std):>9s}  {'yes' if p.identifiable else 'no'}")
    for p in cal.params:
        if not p.fitted:
            print(f"{p.name:24s} held at {_fmt(p.value)}: sensitivity {p.sensitivity:.3g}, share explained by the "
                  f"fitted parameters {_fmt(p.collinearity)} (not fitted)")
    for label, before, after in (("fitted trials", cal.gap_before, cal.gap_after),
                                 ("held-out trials", cal.holdout_before, cal.holdout_after)):
        if not before.get("n_trials"):
            print(f"{label}: none")
            continue
        print(f"{label} ({before['n_trials']}): |advance gap| {100 * before['mean_abs_advance_gap']:.1f}% -> "
              f"{100 * after['mean_abs_advance_gap']:.1f}%, slip {100 * before['mean_slip']:.1f}% -> "
              f"{100 * after['mean_slip']:.1f}%, heading drift {before['mean_abs_heading_drift_deg']:.1f} -> "
              f"{after['mean_abs_heading_drift_deg']:.1f} deg/cycle, torque {before['mean_tau_rms_nm']:.2f} -> "
              f"{after['mean_tau_rms_nm']:.2f} N m RMS (nominal twin -> fitted)")
    print(f"{cal.n_evals} evaluations in {cal.wall_s:.0f} s on {cal.workers} workers; wrote {out}")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cobra_twin.ingest import find_trials
    from cobra_twin.pipeline.replay_stage import open_case
    from cobra_twin.replay.calibrate import CalibrationConfig, calibrate
    from cobra_twin.replay.profile import save_profile

    if args.out.suffix not in (".yaml", ".yml"):
        raise ConfigError(f"--out {args.out}: give a .yaml file for the profile")
    cfg = CalibrationConfig(max_evals=args.max_evals, workers=args.workers)
    refs = list(find_trials(args.trials))
    tty = sys.stderr.isatty()
    cases = [open_case(ref.path, contacts=False, topic_map=args.topic_map)[0]
             for ref in tqdm(refs, desc="reading trials", unit="trial", file=sys.stderr, disable=not tty)]
    fit, hold = _split(cases, args.holdout_every)
    with tqdm(total=args.max_evals + 12, desc="calibrating", unit="profile", file=sys.stderr, disable=not tty) as bar:
        cal = calibrate(fit, hold, config=cfg, name=args.name or args.out.stem, progress=bar)
    profile = cal.profile
    if args.version != profile.version:
        from dataclasses import replace

        profile = replace(profile, version=args.version)
    save_profile(profile, args.out)
    if args.json:
        print(json.dumps({"out": str(args.out), **profile.to_dict()}, default=str))
    else:
        _print_report(cal, args.out)
    return 0
