"""Replay speed: real-time factor of a replay beside bare PyBullet stepping of the same scene.

One synthetic trial of the perturbed stand-in (gait1, 0.4 Hz, ``--terrain``, ``--duration`` s,
no images) is read once; then, each timed by the process's CPU time (one core; robust on a
loaded machine), best of ``--repeats`` rounds, the four interleaved in every round so that a
change of the machine's load falls on all of them alike:

- ``bare``: the replay's scene (the twin's own set-up: URDF, ground, start pose) stepped by
  PyBullet alone for the same number of steps (1 ms; 2 ms for ``--profile fast``, the
  twin's ``fast`` speed set-up), the replay's recorded torques applied
  each step (one setJointMotorControlArray + stepSimulation): the physics floor;
- ``twin``: ``replay.drive`` (the twin on the log's commands: servo emulation, state reads,
  recording, run view);
- ``gap``: ``replay.session.measure_gap`` on that drive's result (alignment and the whole gap),
  timed on its own (``gap_measure_cpu_s``);
- ``replay``: ``replay.session.replay_case`` (drive, then the gap).

``rtf`` = simulated seconds / CPU seconds; the ratios to ``bare`` say what replay adds on
top of the physics (the collision cost itself is the twin-speed work, not replay's). Target:
replay >= 20x real time on one core. The last line is one JSON object.

    python benchmarks/replay_speed.py [--duration 10] [--repeats 3] [--terrain rigid] [--profile fast]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

RTF_TARGET = 20.0


def _cpu(fn: Any) -> tuple[float, Any]:
    c0 = time.process_time()
    out = fn()
    return time.process_time() - c0, out


def bare_stepping(case: Any, tau: np.ndarray, span_s: float, speed: str = "paper") -> int:
    """The replay's scene stepped by PyBullet alone at the step of the speed set-up ``speed``,
    the recorded torques held between samples; returns the number of steps."""
    import pybullet as p

    from cobra_twin.model.spec import COBRA
    from cobra_twin.model.urdf import write_urdf
    from cobra_twin.replay.drive import ReplayStart
    from cobra_twin.replay.profile import NOMINAL
    from cobra_twin.sim.twin import SimConfig, Twin

    start = ReplayStart.of_run(case.hw)
    cfg = SimConfig.profile(speed, start_xy_m=start.head_xy_m, start_heading_rad=start.heading_rad,
                            initial_q_rad=tuple(float(x) for x in start.q0_rad))
    n_steps = int(round(span_s / cfg.dt_s))
    twin = Twin(COBRA, NOMINAL.terrain(case.terrain), cfg)
    cid = p.connect(p.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            urdf = write_urdf(COBRA, Path(tmp) / "cobra.urdf", collision=cfg.collision)
            # the twin's own scene set-up (private, on purpose: the same scene, not a copy of it)
            robot, _, _, _ = twin._setup(cid, urdf, np.asarray(start.q0_rad), False, np.random.default_rng(0))
        joints = list(range(COBRA.n_joints))
        every = max(1, n_steps // tau.shape[0])
        set_js, step, torque = p.setJointMotorControlArray, p.stepSimulation, p.TORQUE_CONTROL
        for i in range(n_steps):
            set_js(robot, joints, torque, forces=tau[min(i // every, tau.shape[0] - 1)].tolist(), physicsClientId=cid)
            step(physicsClientId=cid)
    finally:
        p.disconnect(physicsClientId=cid)
    return n_steps


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="trial length, s (default 10)")
    ap.add_argument("--repeats", type=int, default=3, help="rounds, best of N (default 3)")
    ap.add_argument("--terrain", default="rigid", help="trial terrain: rigid or sand (default rigid)")
    ap.add_argument("--profile", default="nominal", help="twin profile name or file (default nominal)")
    args = ap.parse_args(argv)

    from cobra_twin.datasets.bag_export import write_trial
    from cobra_twin.datasets.trial import TrialConfig, generate_trial
    from cobra_twin.pipeline.replay_stage import open_case
    from cobra_twin.replay.drive import ReplayStart, drive
    from cobra_twin.replay.profile import load_profile
    from cobra_twin.replay.session import measure_gap, replay_case

    profile = load_profile(args.profile)
    with tempfile.TemporaryDirectory(prefix="cobra_rs_") as tmp:
        cfg = TrialConfig(gait="gait1", terrain=args.terrain, freq_hz=0.4, duration_s=args.duration, seed=5,
                          images=False)
        log = write_trial(generate_trial(cfg).recording, Path(tmp) / "t.mcap", "mcap")
        t_open, (case, _, _) = _cpu(lambda: open_case(log, contacts=False))
    span = case.hw.duration_s + 0.05
    n_steps = 0
    best = dict.fromkeys(("twin", "bare", "gap", "replay"), float("inf"))
    tau = None
    for _ in range(max(1, args.repeats)):
        t, rep = _cpu(lambda: drive(case.track, ReplayStart.of_run(case.hw), span, case.terrain, profile=profile,
                                    t0_ns=case.hw.t0_ns))
        best["twin"] = min(best["twin"], t)
        if tau is None:
            tau = rep.sim.joints.filter(like="tau_").to_numpy(np.float64)
        t_bare, n_steps = _cpu(lambda: bare_stepping(case, tau, span, profile.speed))
        times = {"bare": t_bare,
                 "gap": _cpu(lambda: measure_gap(case, rep, profile))[0],
                 "replay": _cpu(lambda: replay_case(case, profile))[0]}
        best.update({k: min(best[k], v) for k, v in times.items()})
    rtf = {k: span / best[k] for k in ("bare", "twin", "replay")}
    out = {"rtf_replay": round(rtf["replay"], 2), "rtf_target": RTF_TARGET, "rtf_twin": round(rtf["twin"], 2),
           "rtf_bare_pybullet": round(rtf["bare"], 2), "ratio_replay_to_bare": round(rtf["replay"] / rtf["bare"], 3),
           "ratio_twin_to_bare": round(rtf["twin"] / rtf["bare"], 3),
           "gap_measure_cpu_s": round(best["gap"], 3), "open_log_cpu_s": round(t_open, 3),
           "sim_s": round(span, 3), "steps": n_steps, "terrain": args.terrain, "profile": profile.name,
           "speed_setup": profile.speed,
           "load_avg_1min": round(os.getloadavg()[0], 2), "pass": bool(rtf["replay"] >= RTF_TARGET)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
