"""``cobra-twin contacts LOG --out DIR``: per-link contact onsets from joint-torque residuals."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from cobra_twin.errors import ConfigError, ContactError

_HELP = """\
Infer which of COBRA's twelve links touch the ground, and when, from the joint torques
(servo current through the servo model) and the head IMU alone: a floating-base
rigid-body residual (generalised-momentum observer, or direct inverse dynamics), explained
sample by sample by non-negative forces inside the friction cone under each link, then a
hysteresis with thresholds from the trial's own noise floor.

Methods:
  observer          momentum observer (De Luca; Haddadin et al., T-RO 2017) (default)
  inverse-dynamics  direct inverse-dynamics residual, for comparison
  quasi-static      gravity and torques only (no inertial terms), for comparison
  threshold         naive baseline: |measured torque| of a link's joints vs its median

Writes into --out:
  events.parquet      onset / lift-off events: link, link_index, event, t_s, fn_n
  timeline.parquet    per-sample state and estimated normal force per link
  duty.json           duty factor per link, overall, and per gait cycle
  gait_diagram.png    links x time (with truth beside it when the log has it)
  metrics.json        only when the log carries /groundtruth/contacts: state F1, onset F1
                      (+-50 ms), onset latency, normal-force RMSE / correlation, duty error

Times are seconds since the first joint_states message."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("contacts", help="contact onsets per link from joint-torque residuals",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, help="log file or folder (MCAP, ROS 2 bag, ROS 1 bag)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--method", default="observer",
                   choices=("observer", "inverse-dynamics", "quasi-static", "threshold"),
                   help="detector (default observer)")
    p.add_argument("--ground", default="auto", choices=("auto", "rigid", "deformable", "none"),
                   help="kind of ground, for decoding contact from force and kinematic gap together: "
                        "rigid (contact within ~1 cm of the ground plane) or deformable (sand: links "
                        "sink); none: force alone; auto (default): from the trial metadata's terrain "
                        "(rigid -> rigid, sand -> deformable, else none)")
    p.add_argument("--topic-map", type=Path, default=None, metavar="F",
                   help="YAML file of 'role: topic' pairs overriding the contract defaults")
    p.add_argument("--backlash-deg", type=float, default=5.0, metavar="DEG",
                   help="servo play the joint encoders see (default 5, half the paper's 'up to "
                        "10 deg'); 0 for logs of the ideal twin")
    p.add_argument("--skip", type=float, default=1.0, metavar="S",
                   help="seconds at the start left out of the scores (settling; default 1)")
    p.add_argument("--json", action="store_true", help="print a summary as one JSON object")
    p.set_defaults(func=run)


def _period_s(metadata: Any, est_period: float | None) -> float | None:
    try:
        f = float(metadata.get("freq_hz", "nan"))
    except (TypeError, ValueError):
        f = float("nan")
    return 1.0 / f if np.isfinite(f) and f > 0 else est_period


def run(args: argparse.Namespace) -> int:
    from cobra_twin.estimation.contacts.detect import ground_kind, make_detector
    from cobra_twin.estimation.contacts.dynamics import ChainModel
    from cobra_twin.estimation.contacts.inputs import motion_from_trial
    from cobra_twin.estimation.contacts.plot import gait_diagram
    from cobra_twin.ingest import open_trial
    from cobra_twin.model.spec import COBRA

    if not 0 <= args.backlash_deg < 20:
        raise ConfigError(f"--backlash-deg is {args.backlash_deg}; give 0 .. 20 degrees")
    if args.skip < 0:
        raise ConfigError(f"--skip is {args.skip} s; give a non-negative number of seconds")
    t_start = time.perf_counter()
    trial = open_trial(args.log, args.topic_map, require=("joint_states", "imu"))
    motion = motion_from_trial(trial, COBRA.n_joints)
    model = ChainModel.from_spec(COBRA)
    period = _period_s(trial.metadata, None)
    params: dict[str, Any] = {}
    if args.method != "threshold":
        params["backlash_rad"] = math.radians(args.backlash_deg) if args.backlash_deg > 0 else None
        params["ground"] = (ground_kind(trial.metadata) if args.ground == "auto"
                            else None if args.ground == "none" else args.ground)
    est = make_detector(args.method, model, **params).detect(motion, period)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        est.events.to_parquet(args.out / "events.parquet", index=False)
        est.timeline().to_parquet(args.out / "timeline.parquet", index=False)
    except (OSError, ImportError, ValueError) as err:
        raise ContactError(f"cannot write Parquet into {args.out}: {err}") from err
    duty = {
        "method": est.method, "duty_factor": est.duty_factor, "period_s": est.period_s,
        "per_link": dict(zip(est.link_names, map(float, est.duty_per_link), strict=True)),
        "per_cycle": est.duty_per_cycle.to_dict(orient="records"),
        "thresholds": est.thresholds,
    }
    (args.out / "duty.json").write_text(json.dumps(duty, indent=2), encoding="utf-8")
    metrics = _score(trial, est, args)
    truth_state = metrics.pop("_truth_state", None) if metrics else None
    trial_id = trial.metadata.get("trial_id", args.log.name)
    gait_diagram(args.out / "gait_diagram.png", est.t_s, est.state, est.link_names,
                 f"{trial_id} ({est.method})", truth_state)
    elapsed = time.perf_counter() - t_start
    summary = {"log": str(args.log), "out": str(args.out), "method": est.method,
               "duration_s": motion.duration_s, "n_events": int(len(est.events)),
               "duty_factor": est.duty_factor, "elapsed_s": elapsed,
               "metrics": metrics}
    if metrics is not None:
        (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2), encoding="utf-8")
    if args.json:
        print(json.dumps(summary))
    else:
        line = f"{len(est.events)} events, duty factor {est.duty_factor:.3f} ({est.method})"
        if metrics is not None:
            line += (f"; state F1 {metrics['state_f1']:.3f}, onset F1 {metrics['onset_f1']:.3f}, "
                     f"duty error {metrics['duty_error']:.3f}")
        print(f"{line}; wrote {args.out}", file=sys.stdout)
    return 0


def _score(trial: Any, est: Any, args: argparse.Namespace) -> dict[str, Any] | None:
    from cobra_twin.estimation.contacts.score import resample_truth, score_trial, truth_from_trial

    score = score_trial(trial, est, t_from_s=args.skip)
    if score is None:
        return None
    out = score.to_dict()
    out["skip_s"] = args.skip
    state, _ = resample_truth(truth_from_trial(trial, len(est.link_names)), est.t_s)
    out["_truth_state"] = state
    return out
