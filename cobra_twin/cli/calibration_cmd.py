"""``cobra-twin calibration LOG``: what a log implies about its sensor rig, as a starting YAML file."""

from __future__ import annotations

import argparse
from pathlib import Path

from cobra_twin.cli._options import add_calibration, add_topic_map
from cobra_twin.errors import CobraTwinError, ConfigError, IngestError

_HELP = """\
Print the calibration a log implies, in the format --calibration reads: the body frame,
the IMU's frame and pose in the body (T_body_imu), the odometry's (T_body_odom), the
cameras' intrinsics and poses, time offsets and noise. Frames come from the messages
(IMU frame_id, odometry child_frame_id, camera_info frame_id) and transforms from
/tf_static under whatever names the log uses; noise from the messages' covariances.
Every value is commented with where it came from; "not in the log" marks what to fill
in (or leave null: the estimator then uses its generic value and says so).

  cobra-twin calibration robot.bag > robot.yaml      # edit, then
  cobra-twin estimate robot.bag --calibration robot.yaml --sensors imu,odom --out est/"""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("calibration", help="print the sensor calibration a log implies (YAML)",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, help="log file or folder")
    p.add_argument("--body-frame", default=None, metavar="FRAME",
                   help="frame the transforms are given in (default: head_link, else the odometry's "
                        "child frame, else the top of /tf_static above the IMU)")
    add_calibration(p, "a calibration file to merge over what the log implies (print the result)")
    add_topic_map(p)
    p.add_argument("--out", type=Path, default=None, metavar="FILE",
                   help="write the YAML here instead of printing it (refuses an existing file)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from cobra_twin.ingest import open_trial
    from cobra_twin.ingest.calibration import resolve_calibration
    from cobra_twin.ingest.calibration_file import calibration_yaml, load_calibration

    if args.out is not None and args.out.exists():
        raise ConfigError(f"--out {args.out} exists; give a new file name")
    if args.out is not None and not args.out.parent.is_dir():
        raise ConfigError(f"--out {args.out}: folder {args.out.parent} does not exist")
    file = load_calibration(args.calibration) if args.calibration is not None else None
    try:
        trial = open_trial(args.log, args.topic_map)
    except CobraTwinError:
        raise
    except Exception as err:  # a reader bug still gets one line, never a traceback
        first = str(err).splitlines()[0] if str(err) else ""
        raise IngestError(f"{args.log}: could not be read ({type(err).__name__}: {first})") from err
    try:
        cal = resolve_calibration(trial, file, args.body_frame)
    finally:
        if trial.images is not None:
            trial.images.close()
    header = (f"cobra-twin calibration of {trial.source}\n"
              f"what the log implies{' with ' + str(args.calibration) + ' over it' if file else ''}; "
              f"pass it to estimate, analyze or demo with --calibration")
    text = calibration_yaml(cal, header)
    if args.out is None:
        print(text, end="")
        return 0
    try:
        args.out.write_text(text, encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"--out {args.out}: cannot write ({err})") from err
    print(f"calibration: written to {args.out}")
    return 0
