"""``cobra-twin contacts LOG --out DIR``: per-link contact onsets from joint-torque residuals."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from cobra_twin.cli._options import add_strict, add_topic_map, finish_verdict
from cobra_twin.errors import ConfigError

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

Writes into --out (the result-folder schema every verb shares):
  contact_events.parquet    onset / lift-off events: link, link_index, event, t_ns, t_s, fn_n
  contact_timeline.parquet  per-sample state and estimated normal force per link
  metrics.json              the contacts section: duty factor per link, overall and per gait
                            cycle, thresholds, and where the log carries /groundtruth/contacts
                            the scores: state F1, onset F1 (+-50 ms), onset latency,
                            normal-force RMSE / correlation, duty error
  gait_diagram.png          links x time (with truth beside it when the log has it)

t_ns is on the log's clock; t_s counts seconds from t0_ns (in metrics.json), the first
joint_states stamp."""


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
    add_topic_map(p)
    p.add_argument("--backlash-deg", type=float, default=None, metavar="DEG",
                   help="servo play the joint encoders see (default 5, half the paper's 'up to "
                        "10 deg'); 0 for logs of the ideal twin")
    p.add_argument("--play-fit", action=argparse.BooleanOptionalAction, default=True,
                   help="refit the link angles behind the play so the links found loaded lie on one ground "
                        "plane, then fit the forces again (default on; only where a straight still start "
                        "shows the ground one plane, see the README); --no-play-fit: the torque-sign "
                        "model's link angles alone")
    p.add_argument("--junction", action=argparse.BooleanOptionalAction, default=True,
                   help="on rigid ground, for a robot whose shells are round underneath (from its robot "
                        "description), give a load at a joint only to the lower of the two links meeting there "
                        "(default on; --no-junction: to either)")
    p.add_argument("--skip", type=float, default=1.0, metavar="S",
                   help="seconds at the start left out of the scores (settling; default 1)")
    add_strict(p)
    p.add_argument("--json", action="store_true", help="print a summary as one JSON object")
    p.set_defaults(func=run)


def _period_s(metadata: Any, est_period: float | None) -> float | None:
    try:
        f = float(metadata.get("freq_hz", "nan"))
    except (TypeError, ValueError):
        f = float("nan")
    return 1.0 / f if np.isfinite(f) and f > 0 else est_period


def run(args: argparse.Namespace) -> int:
    from cobra_twin.cli._progress import StageBar
    from cobra_twin.errors import ContactError
    from cobra_twin.estimation.contacts.stage import ContactConfig, infer_contacts
    from cobra_twin.ingest import open_trial
    from cobra_twin.model.spec import COBRA
    from cobra_twin.pipeline import check_out_dir

    if args.skip < 0:
        raise ConfigError(f"--skip is {args.skip} s; give a non-negative number of seconds")
    try:
        cfg = ContactConfig(args.method, args.ground, args.backlash_deg, play_fit=args.play_fit,
                            junction=args.junction)
    except ContactError as err:
        raise ConfigError(f"--backlash-deg / --ground: {err}") from err
    check_out_dir(args.out)
    t_start = time.perf_counter()
    with StageBar(args.log.name, ("read", "contacts", "score", "write")) as bar:
        trial = open_trial(args.log, args.topic_map, require=("joint_states", "imu"), progress=bar)
        bar.stage("contacts")
        est = infer_contacts(trial, cfg, COBRA, _period_s(trial.metadata, None))
        span = float(est.t_s[-1] - est.t_s[0])
        if args.skip >= span:
            raise ConfigError(f"--skip {args.skip} s leaves nothing of the {span:.1f} s of {args.log} to score")
        bar.stage("score")
        metrics = _score(trial, est, args)
        bar.stage("write")
        verdict = _write(args, trial, est, metrics)
    elapsed = time.perf_counter() - t_start
    if args.json:
        print(json.dumps({"log": str(args.log), "out": str(args.out), "method": est.method, "duration_s": span,
                          "n_events": int(len(est.events)), "duty_factor": est.duty_factor,
                          "elapsed_s": elapsed, "metrics": metrics, "verdict": verdict.to_dict()}))
    else:
        line = f"{len(est.events)} events, duty factor {est.duty_factor:.3f} ({est.method})"
        if metrics is not None:
            line += (f"; state F1 {metrics['state_f1']:.3f}, onset F1 {metrics['onset_f1']:.3f}, "
                     f"duty error {metrics['duty_error']:.3f}")
        print(f"{line}; wrote {args.out}", file=sys.stdout)
    return finish_verdict(verdict, args.strict, args.json)


def _write(args: argparse.Namespace, trial: Any, est: Any, metrics: dict[str, Any] | None) -> Any:
    """The result folder (events, timeline, metrics, gait diagram); returns the input verdict."""
    from cobra_twin.pipeline import ResultWriter, input_verdict
    from cobra_twin.reports.static import gait_diagram_figure, save_png

    truth_state = metrics.pop("_truth_state", None) if metrics else None
    trial_id = str(trial.metadata.get("trial_id", args.log.name))
    t0_ns = int(trial.table("joint_states")["t_ns"].min())
    contacts: dict[str, Any] = {
        "method": est.method, "duty_factor": est.duty_factor, "period_s": est.period_s,
        "duty_per_link": dict(zip(est.link_names, map(float, est.duty_per_link), strict=True)),
        "duty_per_cycle": est.duty_per_cycle.to_dict(orient="records"), "thresholds": est.thresholds,
        "n_events": int(len(est.events))}
    if metrics is not None:
        contacts["score"] = metrics
    with ResultWriter(args.out, verb="contacts", trial_id=trial_id, source=str(trial.source), t0_ns=t0_ns) as w:
        w.table("contact_events", est.events)
        w.table("contact_timeline", est.timeline())
        verdict = input_verdict(trial, ("joint_states", "imu"))
        w.json("metrics", {"metadata": dict(trial.metadata), "verdict": verdict.to_dict(), "contacts": contacts})
        save_png(gait_diagram_figure(np.asarray(est.t_s, np.float64), est.state, truth_state, est.link_names,
                                     f"{trial_id} ({est.method}): links in contact"), w.file("gait_diagram.png"))
    return verdict


def _score(trial: Any, est: Any, args: argparse.Namespace) -> dict[str, Any] | None:
    from cobra_twin.estimation.contacts.score import score_trial
    from cobra_twin.pipeline.truth_series import contact_truth_table

    score = score_trial(trial, est, t_from_s=args.skip)
    if score is None:
        return None
    out = score.to_dict()
    out["skip_s"] = args.skip
    truth = contact_truth_table(est, trial)  # the gait diagram's truth, from the evaluation module
    out["_truth_state"] = None if truth is None else truth.filter(like="contact_").to_numpy(bool)
    return out
