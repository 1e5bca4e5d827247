"""``cobra-twin demo``: the main job on the embedded sample (what ``make demo`` runs)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from cobra_twin.cli._analysis import add_analysis_options, add_output_options, analyze_logs, config_from, finish

_HELP = """\
Run the platform's main job on the embedded sample: one rigid-ground and one sand trial
of COBRA sidewinding with the paper's Gait 1 at 0.3 Hz (20 s each, synthetic, with motion
capture on rigid ground only, as in the paper). The sample is generated once (about two
minutes), deterministically, into the cache folder and reused afterwards.

Then, as `cobra-twin analyze` does: head trajectory from IMU + stereo VO, contact events
from joint-torque residuals, advance per cycle and electrical cost of transport, scored
against the logs' references, and how much advance the gait loses on sand."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("demo", help="the main job on the embedded sample", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("demo_out"), metavar="DIR",
                   help="output folder (default ./demo_out)")
    p.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                   help="where the sample is kept (default $XDG_CACHE_HOME/cobra-twin or ~/.cache/cobra-twin)")
    add_analysis_options(p)
    add_output_options(p)
    p.set_defaults(func=run)


def _cache_dir(arg: Path | None) -> Path | None:
    if arg is not None:
        return arg
    xdg = os.environ.get("XDG_CACHE_HOME")
    return Path(xdg) / "cobra-twin" if xdg else None


def run(args: argparse.Namespace) -> int:
    from cobra_twin.cli._progress import sample_with_bar
    from cobra_twin.pipeline import check_cache_dir, check_out_dir

    cache = _cache_dir(args.cache_dir)
    check_cache_dir(cache)
    paths = sample_with_bar(cache)
    cfg = config_from(args)
    check_out_dir(args.out)
    logs = [(paths[k].stem, paths[k]) for k in ("rigid", "sand")]
    analyses, failures = analyze_logs(logs, args.out, cfg, None, args.topic_map,
                                      report=not args.no_report, recording=not args.no_recording)
    return finish(analyses, failures, args.out, args.json, "cobra-twin demo: Gait 1 at 0.3 Hz, rigid vs sand",
                  args.strict, report=not args.no_report)
