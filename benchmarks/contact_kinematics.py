"""What the joint encoders' view of the body costs contact inference (issue 6, diagnosis).

One synthetic trial (default: gait1 on rigid ground at 0.3 Hz, 12 s, the campaign robot of
``--seed``) is generated here. The detector's kinematic gap (each link's lowest shell point
above a plane fitted under the body, from joint angles and head attitude) is compared with
the true gap from the twin's link poses, and the observer detector is scored twice against
the contact truth:

- on what the log measures: shaft-encoder angles, behind the servo play and the housing
  compliance of the hardware stand-in;
- with the twin's true link angles in place of the encoder angles (an oracle: this script is
  evaluation code, the only place where truth may stand in for a measurement).

The difference is what better joint sensing would buy; the oracle's own shortfall is what
the residual method leaves on the table with perfect kinematics. Also reported: the joint
angle error after the detector's backlash correction, and the gap from a round shell (what
the detector assumed before it used the twin's flat-bottomed shell profile).

Run: ``.venv/bin/python benchmarks/contact_kinematics.py [--terrain rigid] [--seed 0]``.
The last line is one JSON object (figures beside the issue's targets, which they diagnose).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

TARGETS = {"state_f1": 0.85, "onset_f1": 0.85}
GAP_CONTACT_M = 0.006  # a link "touches" by kinematics alone when its gap is under this


def _true_link_gap(run: Any, idx: np.ndarray) -> np.ndarray:
    """Height (N, L) of each link's lowest shell vertex above z = 0 (rigid ground), truth."""
    from cobra_twin.estimation.contacts.dynamics import quat_xyzw_to_matrix
    from cobra_twin.model.spec import COBRA
    from cobra_twin.model.urdf import shell_vertices

    verts = shell_vertices(COBRA)
    links = run.links.iloc[idx]
    out = []
    for k in range(COBRA.n_modules):
        i = f"{k:02d}"
        z = links[f"z_{i}_m"].to_numpy()
        R = quat_xyzw_to_matrix(links[[f"q{c}_{i}" for c in "xyzw"]].to_numpy())
        out.append((z[:, None] + np.einsum("nj,vj->nv", R[:, 2, :], verts)).min(axis=1))
    return np.stack(out, axis=1)


def _gap(model: Any, motion: Any) -> np.ndarray:
    from cobra_twin.estimation.contacts.isolate import IsolationConfig, candidate_points, link_gaps
    from cobra_twin.estimation.contacts.residual import prepare

    cfg = IsolationConfig()
    return link_gaps(candidate_points(model, prepare(model, motion), cfg), cfg.fit_ground_plane)


def _f1(est: np.ndarray, truth: np.ndarray) -> float:
    tp = int((est & truth).sum())
    return 2 * tp / max(2 * tp + int((est ^ truth).sum()), 1)


def measure(gait: str, terrain: str, freq_hz: float, duration_s: float, seed: int) -> dict[str, Any]:
    """Generate the trial, then every figure of the module doc."""
    from cobra_twin.datasets.campaign import CampaignOptions, single_trial
    from cobra_twin.datasets.mcap_writer import write_mcap
    from cobra_twin.datasets.trial import generate_trial
    from cobra_twin.estimation.contacts.detect import ResidualDetector
    from cobra_twin.estimation.contacts.dynamics import ChainModel
    from cobra_twin.estimation.contacts.inputs import backlash_corrected, motion_from_trial
    from cobra_twin.estimation.contacts.score import score_trial
    from cobra_twin.ingest import open_trial
    from cobra_twin.model.spec import COBRA

    options = CampaignOptions(duration_s=duration_s, images=False, seed=seed)
    config = single_trial(gait, terrain, freq_hz, options, trial_id=f"{gait}_{terrain}_kinematics")
    print(f"generating {config.name} ({duration_s:.0f} s, robot seed {seed})", file=sys.stderr)
    result = generate_trial(config)
    with tempfile.TemporaryDirectory(prefix="cobra_contact_kin_") as tmp:
        trial = open_trial(write_mcap(result.recording, Path(tmp) / "trial.mcap"))
        motion = motion_from_trial(trial, COBRA.n_joints)
        run = result.run
        t_log = (trial.table("joint_states")["t_ns"].to_numpy(np.int64) - config.start_ns) * 1e-9
        idx = np.clip(np.searchsorted(run.t_s, t_log), 0, len(run.t_s) - 1)
        q_true = run.joints[[f"q_{k:02d}_rad" for k in range(1, COBRA.n_joints + 1)]].to_numpy()[idx]
        truth = run.contacts[[f"contact_{k:02d}" for k in range(COBRA.n_modules)]].to_numpy(bool)[idx]
        model = ChainModel.from_spec(COBRA)
        detector = ResidualDetector(model, ground="rigid")  # --terrain is rigid
        corrected = backlash_corrected(motion, detector.backlash_rad)
        oracle_motion = replace(motion, q_rad=q_true)
        scored = t_log >= 1.0
        true_gap = _true_link_gap(run, idx)
        true_gap = true_gap - true_gap.min(axis=1, keepdims=True)
        gaps = {
            "measured": _gap(model, corrected),
            "measured_round_shell": _gap(replace(model, shell_profile_yz=None), corrected),
            "oracle": _gap(model, oracle_motion),
        }
        out: dict[str, Any] = {"trial": config.name, "duration_s": duration_s, "robot_seed": seed}
        err = np.degrees(np.sqrt(((corrected.q_rad - q_true)[scored] ** 2).mean(axis=0)))
        out["joint_angle_error_rms_deg_mean"] = float(err.mean())
        out["joint_angle_error_rms_deg_max"] = float(err.max())
        in_contact = truth[scored]
        for name, g in gaps.items():
            e = np.abs(g - true_gap)[scored]
            out[f"gap_error_in_contact_median_mm_{name}"] = 1000.0 * float(np.median(e[in_contact]))
            out[f"gap_only_state_f1_{name}"] = _f1(g[scored] < GAP_CONTACT_M, in_contact)
        for name, m, play in (("measured", motion, detector.backlash_rad), ("oracle", oracle_motion, None)):
            est = replace(detector, backlash_rad=play).detect(m, 1.0 / freq_hz)
            score = score_trial(trial, est, t_from_s=1.0)
            if score is None:
                raise SystemExit(f"{config.name} has no /groundtruth/contacts to score against")
            out[f"observer_state_f1_{name}"] = score.state_f1
            out[f"observer_onset_f1_{name}"] = score.onset_f1
            out[f"observer_duty_error_{name}"] = score.duty_error
        out["truth_short_episode_fraction"] = score.truth_short_episode_fraction
    out.update({f"{k}_target": v for k, v in TARGETS.items()})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gait", default="gait1")
    ap.add_argument("--terrain", default="rigid", choices=["rigid"],
                    help="rigid only: the true gap is measured from the level ground at z = 0")
    ap.add_argument("--freq", type=float, default=0.3, help="gait frequency, Hz")
    ap.add_argument("--duration", type=float, default=12.0, help="trial length, s")
    ap.add_argument("--seed", type=int, default=0, help="campaign seed (the robot and the trial)")
    args = ap.parse_args(argv)
    out = measure(args.gait, args.terrain, args.freq, args.duration, args.seed)
    for key, value in out.items():
        if isinstance(value, float):
            print(f"  {key:48s} {value:8.3f}", file=sys.stderr)
    print(json.dumps(out, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
