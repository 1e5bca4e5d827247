"""``cobra-twin replay LOG --out DIR``: the trial's own commands through the twin, and the gap."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cobra_twin.cli._options import add_topic_map

_HELP = """\
Replay a field trial in the twin: the twin is driven by the log's own /joint_commands
(resampled to its 1 kHz, the servo emulation in between), started from the trial's first
joint angles and head pose (motion capture where the log has it, else the IMU + stereo
estimate), on the terrain the trial's metadata names, with the nominal twin or a calibrated
profile (--terrain-profile). Both runs are measured by the same locomotion code and cut into
the same cycles of the commanded gait, and the gap is reported per cycle and per trial:
advance per cycle twin vs hardware (gap, slip = 1 - hardware / twin advance), heading drift,
joint tracking error and residual lag, torque and current error per joint, contact duty and
phase per link, mechanical and electrical energy, head path error (raw and after SE(3)).

Writes into --out (the result-folder schema every verb shares):
  metrics.json            the replay section (gap), the runs' headers, notes
  run_twin.parquet        the twin's run (run-table columns, t_ns on the log's clock)
  run_<source>.parquet    the hardware run it was held against (source mocap or estimate)
  replay_cycles.parquet   one row per steady cycle: twin against hardware"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("replay", help="replay a trial's commands in the twin and measure the gap",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, help="log file or folder (MCAP, ROS 2 bag, ROS 1 bag)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--terrain-profile", default="nominal", metavar="NAME_OR_FILE",
                   help="twin profile: 'nominal' (default, the paper's twin at its 1 ms step), 'fast' (the "
                        "same at 2 ms, about 1.7x quicker) or a YAML file from cobra-twin calibrate")
    p.add_argument("--terrain", default=None, choices=("rigid", "sand"),
                   help="the ground to replay on (default: the trial's metadata)")
    add_topic_map(p)
    p.add_argument("--json", action="store_true", help="print the gap as one JSON object")
    p.set_defaults(func=run)


def _summary_line(gap: Any, trial_id: str, profile: str) -> str:
    return (f"{trial_id}: {gap.n_cycles} cycles, advance/cycle twin {gap.advance_per_cycle_twin_m:.3f} m vs "
            f"hardware {gap.advance_per_cycle_hw_m:.3f} m (gap {100 * gap.advance_gap:+.1f}%, slip "
            f"{100 * gap.slip:.1f}%), heading drift {gap.heading_drift_per_cycle_deg:+.1f} deg/cycle, joints "
            f"{gap.joint_rms_deg:.2f} deg RMS (lag {1e3 * gap.residual_lag_s:.0f} ms), torque "
            f"{gap.tau_rms_nm if gap.tau_rms_nm is not None else float('nan'):.2f} N m RMS [profile {profile}]")


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from cobra_twin.pipeline import check_out_dir
    from cobra_twin.pipeline.replay_stage import ReplayOutcome, open_case, write_replay
    from cobra_twin.replay.profile import load_profile
    from cobra_twin.replay.session import replay_case

    profile = load_profile(args.terrain_profile)
    check_out_dir(args.out)
    with tqdm(total=3, desc="replay", unit="stage", file=sys.stderr, disable=not sys.stderr.isatty()) as bar:
        bar.set_postfix_str("reading the log")
        case, source, notes = open_case(args.log, terrain=args.terrain, topic_map=args.topic_map)
        bar.update()
        bar.set_postfix_str(f"twin, {case.hw.duration_s:.0f} s on {case.terrain}")
        result = replay_case(case, profile)
        bar.update()
        bar.set_postfix_str("writing")
        write_replay(ReplayOutcome("done", "", result, source), args.out, source=str(args.log), notes=notes)
        bar.update()
    if args.json:
        print(json.dumps({"log": str(args.log), "out": str(args.out), "profile": profile.name,
                          "gap": result.gap.to_dict()}, default=str))
    else:
        print(_summary_line(result.gap, case.trial_id, profile.name))
        for note in notes:
            print(f"note: {note}")
        print(f"wrote {args.out}")
    return 0
