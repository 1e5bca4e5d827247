"""``cobra-twin view LOG_OR_RESULT``: a trial as a rerun recording, hardware beside the twin."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path
from typing import Any

from cobra_twin.cli._options import add_topic_map
from cobra_twin.errors import ConfigError

_HELP = """\
Show one trial in the rerun viewer: the hardware under /hw and the twin under /sim on one
timeline (log_clock: the log's clock, ns). Per side: the links as capsules posed from the
joint angles and the head pose, the head frame and path, the contacts as coloured points
under the links (green touching, grey not), and per joint the angle, the torque, and
(where a twin run exists) the torque residual hardware - twin; per link the contact state.
The left stereo image of the log is re-encoded as JPEG at --image-hz (default 2 Hz). The
default layout (blueprint) is stored in the file: the two 3-D views side by side, the
image, and one tab of plots per signal.

LOG_OR_RESULT is either a result folder of 'cobra-twin analyze' (the runs, contacts and,
once replayed, run_twin.parquet are read back; the images come from the log metrics.json
names, or --log), or a log, which is analysed first (a minute or so for a 20 s trial).

Where the recording goes (one of): --save FILE.rrd (default: trial.rrd in the result
folder, or <log name>.rrd here for a log; open it with 'rerun FILE.rrd'), --spawn (a new
viewer window: needs a display), --connect HOST:PORT (a viewer already listening, e.g.
'rerun' started elsewhere; default port 9876)."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("view", help="a trial as a rerun recording (hardware beside the twin)", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("target", type=Path, metavar="LOG_OR_RESULT", help="a result folder of 'analyze', or a log")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--save", type=Path, default=None, metavar="FILE.rrd", help="write the recording to this file")
    where.add_argument("--spawn", action="store_true", help="open a new rerun viewer and stream to it")
    where.add_argument("--connect", default=None, metavar="HOST:PORT",
                       help="stream to a running viewer (HOST:PORT or a rerun+http://.../proxy URL)")
    p.add_argument("--log", type=Path, default=None, metavar="LOG",
                   help="the trial's log for the stereo images (default: the source metrics.json names)")
    p.add_argument("--image-hz", type=float, default=2.0, metavar="HZ",
                   help="rate of the left stereo image in the recording (default 2; 0 leaves it out)")
    p.add_argument("--results", type=Path, default=None, metavar="DIR",
                   help="for a log: keep its analysis in this folder (default: a temporary folder)")
    add_topic_map(p)
    p.set_defaults(func=run)


def _is_result(path: Path) -> bool:
    return path.is_dir() and (path / "metrics.json").is_file()


def _analyse(log: Path, folder: Path, topic_map: Path | None) -> None:
    from cobra_twin.pipeline import analyze_trial, write_analysis

    print(f"analysing {log} first (estimate, contacts, runs)", file=sys.stderr, flush=True)
    write_analysis(analyze_trial(log, topic_map=topic_map), folder)


def _record(args: argparse.Namespace, folder: Path, log: Path | None, default_out: Path) -> Any:
    from cobra_twin.viewer import RecordingOptions, inputs_from_folder, save_recording, stream_recording

    opts = RecordingOptions(image_hz=args.image_hz)
    inputs = inputs_from_folder(folder, log, topic_map=args.topic_map, images=opts.image_hz > 0)
    if args.spawn or args.connect:
        return stream_recording(inputs, spawn=args.spawn, connect=args.connect, options=opts)
    return save_recording(inputs, args.save or default_out, opts)


def run(args: argparse.Namespace) -> int:
    from cobra_twin.viewer import RECORDING_NAME, describe
    from cobra_twin.viewer.recording import check_can_spawn, check_reachable, grpc_url

    target: Path = args.target
    if not target.exists():
        raise ConfigError(f"{target} does not exist; give a result folder of 'cobra-twin analyze' or a log")
    if args.spawn:  # before any reading: the answers do not depend on the trial
        check_can_spawn()
    if args.connect:
        check_reachable(grpc_url(args.connect))
    if _is_result(target):
        summary = _record(args, target, args.log, target / RECORDING_NAME)
    elif args.results is not None:
        _analyse(target, args.results, args.topic_map)
        summary = _record(args, args.results, args.log or target, Path(f"{target.stem}.rrd"))
    else:
        with tempfile.TemporaryDirectory(prefix="cobra-twin-view.") as tmp:
            folder = Path(tmp) / target.stem
            _analyse(target, folder, args.topic_map)
            summary = _record(args, folder, args.log or target, Path(f"{target.stem}.rrd"))
    for note in summary.notes:
        print(f"note: {note}", file=sys.stderr)
    sent = " (sent to a new viewer)" if args.spawn else f" (sent to {grpc_url(args.connect)})" if args.connect else ""
    print(f"recording{sent}: {describe(summary)}")
    return 0
