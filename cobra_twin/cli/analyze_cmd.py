"""``cobra-twin analyze LOG [LOG ...] --out DIR``: the whole one-trial analysis, per log."""

from __future__ import annotations

import argparse
from pathlib import Path

from cobra_twin.cli._analysis import add_analysis_options, add_output_options, analyze_logs, config_from, finish

_HELP = """\
Analyse trial logs end to end (any format ingest reads): head trajectory from the IMU and
stereo VO in the error-state EKF, contact events per link from joint-torque residuals,
and the locomotion figures measured from the log: advance per gait cycle (motion capture
where the log has it, else the estimate), speed, electrical power from the servo currents
and the pack voltage, electrical cost of transport. Where the log carries a reference
(mocap, or a simulated log's truth) the trajectory and contacts are scored.

Given rigid and sand trials of the same gait and frequency, says how much advance per
cycle the gait loses on sand.

Advance per cycle is the whole-body centre of mass over whole steady gait cycles: the
still start, the ramp and the stop are found from /joint_commands (override with --steady,
--freq-hz). A trial whose figures rest on damaged or missing input is marked DEGRADED
with the reason; --strict makes that exit code 4. A trial that cannot be analysed is
reported and the others go on (exit code of the worst failure).

Each trial is also replayed in the twin, driven by its own /joint_commands from its first
joint angles and head pose (--replay-profile picks the twin, --no-replay skips it): the gap
between twin and hardware per cycle is in metrics.json 'replay' and replay_cycles.parquet.

Writes into --out: one folder per trial (metrics.json, diagnostics.json, cycles.parquet,
run_<source>.parquet incl. run_twin, trajectory_tum.txt, contact_events.parquet,
contact_timeline.parquet; every table with t_ns on the log's clock; report.html and the
rerun recording trial.rrd unless --no-report / --no-recording), summary.json, summary.png
and the set's report.html."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("analyze", help="analyse trial logs end to end", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", type=Path, nargs="+", metavar="LOG",
                   help="log files, bag folders, folders of trials, or a campaign.yaml (every trial found is analysed)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--cache-dir", type=Path, default=None, metavar="DIR",
                   help="cache of ingested tables (Parquet) and of each log's VO result, reused by later analyses "
                        "of the same logs (default: none)")
    add_analysis_options(p)
    add_output_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cobra_twin.ingest import find_trials
    from cobra_twin.pipeline import check_cache_dir, check_out_dir

    cfg = config_from(args)
    check_out_dir(args.out)
    check_cache_dir(args.cache_dir)
    logs = [(ref.trial_id, ref.path) for ref in find_trials(args.logs)]
    analyses, failures = analyze_logs(logs, args.out, cfg, args.cache_dir, args.topic_map,
                                      report=not args.no_report, recording=not args.no_recording)
    return finish(analyses, failures, args.out, args.json, "cobra-twin analyze", args.strict,
                  report=not args.no_report)
