"""``cobra-twin estimate LOG --out DIR``: body trajectory from the IMU + VO, contacts, odometry, scored."""

from __future__ import annotations

import argparse
from dataclasses import replace
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from cobra_twin.cli._options import add_calibration, add_strict, add_topic_map, finish_verdict
from cobra_twin.errors import CobraTwinError, ConfigError, EstimationError, IngestError
from cobra_twin.jsonio import to_jsonable

_HELP = """\
Estimate the head trajectory of one trial log with the error-state EKF (driven by the IMU)
fused with stereo visual odometry and, optionally, contact-aided kinematics from the joint
encoders; or VO alone (--sensors vo). Works on any log ingest reads (MCAP, ROS 2 bag,
ROS 1 bag, EuRoC).

Any robot: frames come from /tf_static under the log's own names, the body frame from
--body-frame, a --calibration file, or the log (head_link, else the odometry's child frame);
noise from the messages' covariances where they give them, else the calibration file, else
generic values (the notes say which). Poses past the last aiding measurement (a camera that
stopped, an IMU that outlives the other sensors) are dead reckoning: left out by default.

Writes into --out:
  trajectory_tum.txt   body-frame pose in the world, TUM (t tx ty tz qx qy qz qw), log clock;
                       aided poses only (--dead-reckoning keep: all, the rest listed as such)
  diagnostics.json     filter updates per sensor (accepted, gated, mean NIS), IMU gaps,
                       VO gaps and dropped frames, camera-IMU clock offset
  metrics.json         (with a reference) APE after SE(3) alignment, RPE per metre and per
                       gait cycle, poses associated out of how many, estimate-reference offset
  ref.txt, est.txt     the TUM pair: `evo_ape tum ref.txt est.txt -a` gives the same APE
  top_view.png         estimate (aligned) and reference from above

Sensors: imu, vo, contacts, mocap (absolute poses, for ablations), odom, ahrs.
Reference: mocap, groundtruth (simulated logs; scoring only), a TUM file, none, or auto
(mocap, else groundtruth, else none)."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("estimate", help="estimate and score the head trajectory", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, help="log file or folder")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--sensors", default="imu,vo", metavar="LIST",
                   help="comma-separated sensors to fuse (default imu,vo)")
    p.add_argument("--reference", default="auto", metavar="REF",
                   help="mocap | groundtruth | FILE (TUM) | none | auto (default)")
    p.add_argument("--align", choices=("se3", "sim3", "none"), default="se3",
                   help="alignment before APE (default se3, like evo_ape -a)")
    p.add_argument("--max-diff", type=float, default=0.01, metavar="S",
                   help="largest stamp difference to associate poses, s (default 0.01, evo's)")
    p.add_argument("--clock-offset", default="auto", metavar="S|auto",
                   help="offset added to the estimate's stamps before association (default auto)")
    p.add_argument("--cam-imu-offset", default="auto", metavar="S|auto",
                   help="camera-to-IMU clock offset, s (t_imu = t_cam + S); auto estimates it")
    add_topic_map(p)
    add_calibration(p)
    p.add_argument("--body-frame", default=None, metavar="FRAME",
                   help="frame whose pose is estimated (default: the calibration file's, else head_link, "
                        "else the odometry's child frame, else the top of /tf_static above the IMU)")
    p.add_argument("--dead-reckoning", choices=("cut", "keep"), default="cut",
                   help="poses past the last aiding measurement or in a gap longer than --max-unaided-s: "
                        "left out of trajectory_tum.txt (cut, default) or kept (keep); both are listed in "
                        "diagnostics.json and the notes")
    p.add_argument("--max-unaided-s", type=float, default=0.5, metavar="S",
                   help="longest gap between aiding measurements not counted as dead reckoning (default 0.5)")
    add_strict(p)
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.set_defaults(func=run)


def _float_or_auto(text: str, flag: str) -> float | None:
    if text == "auto":
        return None
    try:
        return float(text)
    except ValueError as err:
        raise ConfigError(f"{flag} {text!r}: give seconds (e.g. 0.03) or 'auto'") from err


def _open(log: Path, topic_map: Path | None, sensors: tuple[str, ...]) -> Any:
    from cobra_twin.ingest import open_trial

    require = ["imu"] if "imu" in sensors else []
    if "vo" in sensors:
        require += ["left_image", "right_image"]
    try:
        return open_trial(log, topic_map, require=tuple(require))
    except CobraTwinError:
        raise
    except Exception as err:  # a reader bug still gets one line, never a traceback
        first = str(err).splitlines()[0] if str(err) else ""
        raise IngestError(f"{log}: could not be read ({type(err).__name__}: {first})") from err


def _gait_cycle_s(metadata: Any) -> float | None:
    try:
        f = float(metadata.get("freq_hz", ""))
    except (TypeError, ValueError):
        return None
    return 1.0 / f if f > 0 else None


def run(args: argparse.Namespace) -> int:
    from cobra_twin.pipeline import check_out_dir

    sensors = tuple(s.strip() for s in args.sensors.split(",") if s.strip())
    if not sensors:
        raise ConfigError("--sensors is empty; give e.g. imu,vo")
    if not (np.isfinite(args.max_diff) and args.max_diff > 0):
        raise ConfigError(f"--max-diff {args.max_diff}: give a positive number of seconds (evo's default is 0.01)")
    offset = _float_or_auto(args.clock_offset, "--clock-offset")
    cam_off = _float_or_auto(args.cam_imu_offset, "--cam-imu-offset")
    if not (np.isfinite(args.max_unaided_s) and args.max_unaided_s > 0):
        raise ConfigError(f"--max-unaided-s {args.max_unaided_s}: give a positive number of seconds")
    check_out_dir(args.out)
    cfg = _estimate_config(args, sensors, cam_off)
    trial = _open(args.log, args.topic_map, sensors)
    try:
        return _run(args, trial, sensors, offset, cfg)
    finally:
        if trial.images is not None:
            trial.images.close()


def _estimate_config(args: argparse.Namespace, sensors: tuple[str, ...], cam_off: float | None) -> Any:
    from cobra_twin.estimation.pipeline import EstimateConfig
    from cobra_twin.ingest.calibration_file import load_calibration

    cal = load_calibration(args.calibration) if args.calibration is not None else None
    return EstimateConfig(sensors=sensors, cam_imu_offset_s=cam_off, calibration=cal, body_frame=args.body_frame,
                          max_unaided_s=float(args.max_unaided_s))


def _run(args: argparse.Namespace, trial: Any, sensors: tuple[str, ...], offset: float | None, cfg: Any) -> int:
    from tqdm import tqdm

    from cobra_twin.estimation.evaluate import evaluate, export_tum_pair, resolve_reference
    from cobra_twin.estimation.pipeline import estimate_trial
    from cobra_twin.estimation.trajectory import write_tum
    from cobra_twin.pipeline import ResultWriter, input_verdict
    from cobra_twin.reports.trajectory import top_view_figure

    try:
        ref = resolve_reference(trial, args.reference)
    except EstimationError as err:
        raise ConfigError(f"--reference: {err}") from err
    n_img = len(trial.images) if trial.images is not None and "vo" in sensors else 0
    with tqdm(total=n_img, desc="stereo VO", unit="pair", file=sys.stderr, disable=n_img == 0) as bar:
        result = estimate_trial(trial, cfg, progress=bar)
    head = result.head if args.dead_reckoning == "keep" else result.aided_head()
    if len(head) < 2:
        raise EstimationError(f"{trial.source}: no pose of the {'+'.join(sensors)} estimate is aided "
                              f"({'; '.join(n for n in result.notes if 'dead reckoning' in n or 'aiding' in n)}): "
                              f"nothing written; add an aiding sensor (vo, odom, contacts, mocap) or pass "
                              f"--dead-reckoning keep to write the dead reckoning")
    ev_dict: dict[str, Any] = {}
    T = None
    if ref is not None:
        try:
            ev = evaluate(head, ref, max_diff_s=args.max_diff, align=args.align,
                          clock_offset_s="auto" if offset is None else offset,
                          gait_cycle_s=_gait_cycle_s(trial.metadata))
        except EstimationError as err:
            if offset is not None:
                raise
            ev = evaluate(head, ref, max_diff_s=args.max_diff, align=args.align, clock_offset_s=0.0,
                          gait_cycle_s=_gait_cycle_s(trial.metadata))
            result = replace(result, notes=result.notes + (f"clock offset not estimated ({err}); 0 used",))
        ev_dict = ev.to_dict()
        T = ev.T_ref_est
    diag = result.diagnostics()
    diag["ingest"] = {"source": trial.source, "format": trial.format, "roles": dict(trial.roles),
                      "validation": trial.report.to_dict()}
    aiding = diag.get("aiding", {})
    metrics: dict[str, Any] = {"sensors": list(sensors), "body_frame": result.body_frame, "n_poses": len(head),
                               "n_poses_estimated": len(result.head), "dead_reckoning": args.dead_reckoning,
                               "dead_reckoning_s": aiding.get("dead_reckoning_s", []),
                               "path_length_est_m": head.path_length_m,
                               "reference": ref.name if ref is not None else None, **ev_dict,
                               "notes": list(result.notes)}
    trial_id = str(trial.metadata.get("trial_id", Path(trial.source).name))
    t0_ns = int(round(float(result.head.t_s[0]) * 1e9))
    title = f"{trial_id}: {'+'.join(sensors)}"
    if ref is not None:
        title += f"\nAPE RMSE {metrics['ape_rmse_m']:.3f} m ({args.align}), {metrics['n_associated']} poses"
    with ResultWriter(args.out, verb="estimate", trial_id=trial_id, source=str(trial.source), t0_ns=t0_ns) as w:
        write_tum(w.file("trajectory_tum.txt"), head)
        w.json("diagnostics", diag)
        verdict = input_verdict(trial, _roles_of(sensors))
        w.json("metrics", {"metadata": dict(trial.metadata), "verdict": verdict.to_dict(), "estimate": metrics})
        if ref is not None:
            export_tum_pair(head, ref, w.path, clock_offset_s=float(metrics["clock_offset_s"]))
        top_view_figure(w.file("top_view.png"), head, ref, T, title)
    out: Path = args.out
    if args.json:
        print(json.dumps({**metrics, "verdict": verdict.to_dict()}, default=to_jsonable))
    else:
        _print_summary(metrics, out)
    return finish_verdict(verdict, args.strict, args.json)


def _roles_of(sensors: tuple[str, ...]) -> tuple[str, ...]:
    """The log roles an estimate with these sensors rests on."""
    by_sensor = {"imu": ("imu",), "vo": ("left_image", "right_image"), "contacts": ("joint_states",),
                 "mocap": ("mocap",), "odom": ("odometry",), "ahrs": ("imu",)}
    return tuple(dict.fromkeys(r for s in sensors for r in by_sensor.get(s, ())))


def _print_summary(m: dict[str, Any], out: Path) -> None:
    cut = m["n_poses_estimated"] - m["n_poses"]
    print(f"estimate: {m['n_poses']} {m['body_frame']} poses with {'+'.join(m['sensors'])}, written to {out}"
          + (f" ({cut} dead-reckoning poses left out)" if cut else ""))
    if m.get("reference"):
        print(f"  reference {m['reference']}: {m['n_associated']} of {m['n_est']} poses associated "
              f"(max diff {m['max_diff_s']} s, clock offset {m['clock_offset_s'] * 1e3:.1f} ms)")
        print(f"  APE RMSE {m['ape_rmse_m']:.4f} m after {m['align']} alignment "
              f"({m['ape_rmse_percent_of_distance']:.2f} % of {m['path_length_ref_m']:.2f} m)")
        if m.get("rpe_per_m_rmse_m") is not None:
            print(f"  RPE per metre {m['rpe_per_m_rmse_m']:.4f} m")
    for n in m.get("notes", []):
        print(f"  note: {n}")
