"""``cobra-twin generate``: synthetic field trials in the robot's own log formats."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cobra_twin.cli import import_pybullet_quietly
from cobra_twin.errors import ConfigError
from cobra_twin.sim.gaits import DEFAULT_RAMP_S

_HELP = """\
Generate synthetic COBRA field trials: a gait run through a perturbed twin (servo
backlash, compliance, friction, lag, mass and friction spread), logged as the robot's
drivers log it (head IMU 200 Hz, stereo 15 Hz, joint states and commands 100 Hz,
battery, mocap on rigid ground only), with ground truth under /groundtruth/.

  cobra-twin generate --campaign paper --out DIR [--repeats N] [--duration S]
      the paper's study {gait1, gait2} x {rigid, sand} x {0.2, 0.3, 0.4 Hz}, N trials
      per cell with different seeds, one robot; writes DIR/campaign.yaml listing them.
  cobra-twin generate --trial gait1 --terrain sand --freq 0.3 --out DIR
      one trial (also listed in DIR/campaign.yaml).
  cobra-twin generate --sample [--cache-dir DIR]
      the embedded demo sample (one rigid, one sand trial of 20 s), generated once into
      a cache folder and reused; prints the two paths.

Trial start and turning (none of it is in the cobra_trial metadata; the analysis must find
the start from /joint_commands, and the turn is nowhere in the commands):
  --still-s S      the robot lies straight and still, zero goals, S seconds before the ramp
  --ramp-s S       the gaits' start-up ramp (2 s)
  --friction-asymmetry MIN MAX
                   a per-trial left/right ground-friction asymmetry (the tail end grips
                   exp(2a) times the head end, |a| drawn in [MIN, MAX], random sign): the
                   body turns; 0.4 0.6 changes the turn by some 3-15 deg per gait cycle

A 60 s trial with images takes one to two minutes on one core."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("generate", help="generate synthetic field trials (MCAP, ROS 2, ROS 1)", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--campaign", choices=["paper"], help="a named campaign of trials")
    what.add_argument("--trial", metavar="GAIT", help="one trial of this gait (gait1, gait2, sidewinding, ...)")
    what.add_argument("--sample", action="store_true", help="make (once) and print the embedded demo sample")
    p.add_argument("--terrain", default="rigid", help="terrain of --trial: rigid (default) or sand")
    p.add_argument("--freq", type=float, default=0.3, metavar="HZ", help="gait frequency of --trial (0.3)")
    p.add_argument("--trial-id", default="", metavar="NAME", help="name of --trial (default from its settings)")
    p.add_argument("--out", type=Path, metavar="DIR", help="output folder (required for --campaign/--trial)")
    p.add_argument("--repeats", type=int, default=1, metavar="N", help="trials per campaign cell (1)")
    p.add_argument("--duration", type=float, default=60.0, metavar="S", help="trial length in seconds (60)")
    p.add_argument("--format", default="mcap", choices=["mcap", "ros2", "ros2-mcap", "ros1"],
                   help="log format: mcap (default), ros2 (sqlite3 bag folder), ros2-mcap, ros1 (.bag)")
    p.add_argument("--images", default="raw", choices=["raw", "png"],
                   help="image messages: raw sensor_msgs/Image (default) or png CompressedImage")
    p.add_argument("--no-images", action="store_true", help="write black frames instead of rendering (fast)")
    p.add_argument("--resolution", default="424x240", choices=["424x240", "848x480"], help="stereo size")
    p.add_argument("--seed", type=int, default=0, help="campaign seed: the robot and every trial seed (0)")
    p.add_argument("--overwrite", action="store_true", help="replace trials that exist in --out")
    p.add_argument("--only", default=None, metavar="REGEX",
                   help="of a --campaign, only the trials whose id matches (e.g. '_r01$': the first repeat "
                        "of every cell, with the same seeds as in the whole campaign)")
    p.add_argument("--robot", default="perturbed", choices=["perturbed", "nominal"],
                   help="perturbed: the hardware stand-in (default); nominal: no play, lag or spread")
    p.add_argument("--backlash-deg", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                   help="servo play of the robot, drawn per joint in [MIN, MAX] deg (default 2 10, "
                        "the paper's 'up to 10 deg'); 0 0 for a robot without play")
    p.add_argument("--still-s", type=float, default=0.0, metavar="S",
                   help="still start: lie straight with zero goals for S s before the ramp (0)")
    p.add_argument("--ramp-s", type=float, default=DEFAULT_RAMP_S, metavar="S",
                   help=f"gait start-up ramp, s ({DEFAULT_RAMP_S:g})")
    p.add_argument("--friction-asymmetry", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                   help="per-trial left/right friction asymmetry |a| drawn in [MIN, MAX] with a random sign "
                        "(tail/head friction exp(2a)); the body turns. Default none; 0.4 0.6 adds or "
                        "takes some 3-15 deg of turn per gait cycle")
    p.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                   help="sample cache (default $XDG_CACHE_HOME/cobra-twin or ~/.cache/cobra-twin)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=run)


def _progress(total: int, desc: str, unit: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, leave=False)


def _run_sample(args: argparse.Namespace) -> int:
    import os

    from cobra_twin.cli._progress import sample_with_bar
    from cobra_twin.datasets.sample import default_cache_dir
    from cobra_twin.pipeline import check_cache_dir

    cache = args.cache_dir
    if cache is None and os.environ.get("XDG_CACHE_HOME"):
        cache = Path(os.environ["XDG_CACHE_HOME"]) / "cobra-twin"
    cache = cache if cache is not None else default_cache_dir()
    check_cache_dir(cache)
    paths = sample_with_bar(cache)
    if args.json:
        print(json.dumps({k: str(v) for k, v in paths.items()}))
    else:
        for terrain, path in paths.items():
            print(f"{terrain}\t{path}")
    return 0


def _matching(trials: list[Any], pattern: str) -> list[Any]:
    import re

    try:
        rx = re.compile(pattern)
    except re.error as err:
        raise ConfigError(f"--only {pattern!r} is not a regular expression: {err}") from err
    kept = [t for t in trials if rx.search(t.name)]
    if not kept:
        raise ConfigError(f"--only {pattern!r} matches none of the campaign's trial ids "
                          f"(e.g. {trials[0].name})")
    return kept


def run(args: argparse.Namespace) -> int:
    from cobra_twin.datasets.campaign import CampaignOptions, campaign_trials, generate_trials, single_trial

    import_pybullet_quietly()  # main() did it already; kept so run() is safe when called directly
    if args.sample:
        return _run_sample(args)
    if args.out is None:
        raise ConfigError("--out DIR is required with --campaign or --trial")
    from cobra_twin.pipeline import check_out_dir

    check_out_dir(args.out)
    options = CampaignOptions(duration_s=args.duration, repeats=args.repeats, seed=args.seed,
                              log_format=args.format, image_format=args.images, resolution=args.resolution,
                              images=not args.no_images, overwrite=args.overwrite,
                              robot_kind=args.robot,
                              backlash_deg=tuple(args.backlash_deg) if args.backlash_deg else None,
                              friction_asymmetry=tuple(args.friction_asymmetry) if args.friction_asymmetry else None,
                              still_s=args.still_s, ramp_s=args.ramp_s)
    if args.campaign:
        trials = campaign_trials(args.campaign, options)
        name = args.campaign
        if args.only is not None:
            trials = _matching(trials, args.only)
    else:
        trials = [single_trial(args.trial, args.terrain, args.freq, options, args.trial_id)]
        name = "single"
    frames_per_trial = int(args.duration * 15.0) + 1
    bar = _progress(len(trials) * frames_per_trial, f"generate {name}", "pair")
    done_before = [0]

    def on_trial(k: int, n: int, trial_id: str) -> None:
        bar.set_postfix_str(f"trial {k + 1}/{n} {trial_id}")
        done_before[0] = bar.n

    def on_frame(done: int, total: int) -> None:
        bar.n = done_before[0] + done
        if done % 15 == 0 or done == total:
            bar.refresh()

    try:
        manifest = generate_trials(name, trials, args.out, options, on_trial, on_frame)
    finally:
        bar.close()
    doc = {"manifest": str(manifest), "trials": len(trials), "format": args.format, "out": str(args.out)}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"wrote {len(trials)} trial(s) to {args.out} ({args.format}); manifest {manifest}")
    return 0
