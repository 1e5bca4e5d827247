"""Real-time factor of the twin on rigid ground and sand, beside bare PyBullet stepping of the same scene.

For each terrain, the paper's Gait 1 (sidewinding 40/20 deg, 0.3 Hz) for ``--duration``
simulated seconds:

- ``twin``: ``Twin.run`` with the chosen set-up (``--dt``, ``--record-hz``, ``--collision``,
  ``--solver-iterations``; default the ``SimConfig`` defaults), its time inside
  ``stepSimulation`` reported apart (``physics_us_per_step``) from the rest (the Python loop:
  joint read, PID, torque write, tables, sand drag);
- ``bare``: the same robot on the same ground with the twin's DEFAULT set-up (1 ms, flat-
  bottomed shell), driven through the same commands by PyBullet's own position motors, one
  ``setJointMotorControlArray`` and one ``stepSimulation`` per step and nothing else: the
  floor of what PyBullet costs for this scene, and the same-run reference workload
  (``rtf_ratio`` = twin rtf / bare rtf compares set-ups under any load).

``rtf`` is simulated time over the process's CPU time (what one core delivers; robust on a
shared, loaded machine), ``rtf_wall`` over the wall clock. The last line is one JSON object.

    .venv/bin/python benchmarks/twin_speed.py [--duration 20] [--terrains rigid,sand]
        [--profile fast] [--dt 0.002 --record-hz 100] [--collision crowned] [--repeats 2]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

RTF_TARGET = 20.0


def _twin_run(terrain: Any, sim: dict[str, Any], duration_s: float) -> dict[str, float]:
    import pybullet as p

    from cobra_twin.sim.gaits import make_gait
    from cobra_twin.sim.twin import SimConfig, Twin

    cfg = SimConfig(**sim)
    in_step = [0.0]
    step = p.stepSimulation

    def timed_step(physicsClientId: int = 0) -> None:
        t = time.process_time()
        step(physicsClientId=physicsClientId)
        in_step[0] += time.process_time() - t

    p.stepSimulation = timed_step  # the twin looks it up at the start of each run
    try:
        c0, w0 = time.process_time(), time.perf_counter()
        run = Twin(terrain=terrain, config=cfg).run(make_gait("gait1"), duration_s)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    finally:
        p.stepSimulation = step
    n = int(round(duration_s / cfg.dt_s))
    links = run.contacts.filter(like="contact_").to_numpy().sum(1).mean()
    return {"cpu_s": cpu, "wall_s": wall, "us_per_step": cpu / n * 1e6,
            "physics_us_per_step": in_step[0] / n * 1e6, "steps": n, "mean_links_in_contact": float(links)}


def _bare_run(terrain: Any, duration_s: float) -> dict[str, float]:
    """PyBullet alone: the twin's default scene, position motors tracking the same commands."""
    import numpy as np
    import pybullet as p

    from cobra_twin.model.urdf import write_urdf
    from cobra_twin.sim.gaits import make_gait
    from cobra_twin.sim.twin import SimConfig, Twin

    twin = Twin(terrain=terrain, config=SimConfig())
    qcmd, _ = twin.commands(make_gait("gait1"), duration_s)
    nj = twin.spec.n_joints
    joints = list(range(nj))
    forces = [twin.spec.tau_peak_nm] * nj
    cid = p.connect(p.DIRECT)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            urdf = write_urdf(twin.spec, Path(tmp) / "cobra.urdf")
            robot, *_ = twin._setup(cid, urdf, qcmd[0], False, np.random.default_rng(0))
        targets = qcmd.tolist()
        c0, w0 = time.process_time(), time.perf_counter()
        for q in targets:
            p.setJointMotorControlArray(robot, joints, p.POSITION_CONTROL, targetPositions=q, forces=forces,
                                        physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    finally:
        p.disconnect(physicsClientId=cid)
    return {"cpu_s": cpu, "wall_s": wall, "us_per_step": cpu / len(targets) * 1e6, "steps": len(targets)}


def _best(fn: Any, repeats: int) -> dict[str, float]:
    runs = [fn() for _ in range(max(1, repeats))]
    return min(runs, key=lambda r: r["cpu_s"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds (default 20)")
    ap.add_argument("--terrains", default="rigid,sand", help="comma list (default rigid,sand)")
    ap.add_argument("--profile", default="paper", choices=("paper", "fast"),
                    help="SimConfig speed profile (twin.SPEED_PROFILES); the flags below override it")
    ap.add_argument("--dt", type=float, default=None, help="physics step, s (default SimConfig's)")
    ap.add_argument("--record-hz", type=float, default=None, help="table rate (default SimConfig's)")
    ap.add_argument("--collision", default=None, choices=("shell", "crowned"))
    ap.add_argument("--solver-iterations", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=1, help="best of N runs")
    args = ap.parse_args(argv)

    from cobra_twin.sim.terrain import make_terrain
    from cobra_twin.sim.twin import SPEED_PROFILES

    sim = dict(SPEED_PROFILES[args.profile])
    sim |= {k: v for k, v in (("dt_s", args.dt), ("record_hz", args.record_hz), ("collision", args.collision),
                            ("solver_iterations", args.solver_iterations)) if v is not None}
    out: dict[str, Any] = {"rtf_target": RTF_TARGET, "profile": args.profile, "sim_config": sim,
                           "sim_s": args.duration, "gait": "gait1"}
    passes = []
    for name in args.terrains.split(","):
        terrain = make_terrain(name)
        bare = _best(lambda: _bare_run(terrain, args.duration), args.repeats)
        twin = _best(lambda: _twin_run(terrain, sim, args.duration), args.repeats)
        rtf, rtf_bare = args.duration / twin["cpu_s"], args.duration / bare["cpu_s"]
        out[name] = {
            "rtf": round(rtf, 2), "rtf_wall": round(args.duration / twin["wall_s"], 2),
            "rtf_bare": round(rtf_bare, 2), "rtf_ratio": round(rtf / rtf_bare, 3),
            "us_per_step": round(twin["us_per_step"], 1),
            "physics_us_per_step": round(twin["physics_us_per_step"], 1),
            "python_us_per_step": round(twin["us_per_step"] - twin["physics_us_per_step"], 1),
            "bare_us_per_step": round(bare["us_per_step"], 1),
            "mean_links_in_contact": round(twin["mean_links_in_contact"], 2),
            "pass": bool(rtf >= RTF_TARGET),
        }
        passes.append(rtf >= RTF_TARGET)
        print(f"{name:6s} twin {rtf:6.1f}x ({twin['us_per_step']:.0f} us/step, physics "
              f"{twin['physics_us_per_step']:.0f}), bare PyBullet {rtf_bare:6.1f}x "
              f"({bare['us_per_step']:.0f} us/step), ratio {rtf / rtf_bare:.2f}")
    out["rtf"] = min(out[n]["rtf"] for n in args.terrains.split(","))
    out["load_avg_1min"] = round(os.getloadavg()[0], 2)
    out["pass"] = bool(all(passes))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
