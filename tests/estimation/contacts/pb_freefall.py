"""A floating chain in PyBullet, torque-driven and pushed by a known force (no ground)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.estimation.contacts.residual import MotionInput


def simulate_pushed_chain(urdf: Path, n_joints: int, force_n: np.ndarray, push_link: int,
                          duration_s: float = 1.0, sim_hz: float = 1000.0, log_hz: float = 100.0,
                          seed: int = 0) -> tuple[MotionInput, np.ndarray, np.ndarray]:
    """Run the chain; return its motion at ``log_hz``, the push point relative to the head
    origin per sample (N, 3, world axes) and
    a boolean (N,) saying when the push acted (from 0.4 s on)."""
    rng = np.random.default_rng(seed)
    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -GRAVITY_MPS2, physicsClientId=cid)
        p.setTimeStep(1.0 / sim_hz, physicsClientId=cid)
        body = p.loadURDF(str(urdf), [0, 0, 1.0], flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        for k in range(-1, n_joints):
            p.changeDynamics(body, k, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             physicsClientId=cid)
        p.setJointMotorControlArray(body, list(range(n_joints)), p.VELOCITY_CONTROL,
                                    forces=[0.0] * n_joints, physicsClientId=cid)
        amp, freq, phase = rng.uniform(0.2, 0.5, n_joints), rng.uniform(0.5, 1.5, n_joints), rng.uniform(0, 6, n_joints)
        rows, push_pts, pushed = [], [], []
        n_steps = int(duration_s * sim_hz)
        every = int(sim_hz / log_hz)
        for i in range(n_steps):
            t = i / sim_hz
            st = p.getJointStates(body, list(range(n_joints)), physicsClientId=cid)
            q_goal = amp * np.sin(2 * np.pi * freq * t + phase)
            tau = 2.0 * (q_goal - np.array([s[0] for s in st])) - 0.1 * np.array([s[1] for s in st])
            ls = p.getLinkState(body, push_link - 1, computeForwardKinematics=1, physicsClientId=cid)
            on = t >= 0.4
            if i % every == 0:
                pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
                v, w = p.getBaseVelocity(body, physicsClientId=cid)
                rows.append((t, [s[0] for s in st], [s[1] for s in st], tau.copy(), orn, w, v))
                push_pts.append(np.array(ls[0]) - np.array(pos))
                pushed.append(on)
            p.setJointMotorControlArray(body, list(range(n_joints)), p.TORQUE_CONTROL,
                                        forces=tau.tolist(), physicsClientId=cid)
            if on:
                p.applyExternalForce(body, push_link - 1, force_n.tolist(), ls[0], p.WORLD_FRAME,
                                     physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
    finally:
        p.disconnect(physicsClientId=cid)
    from cobra_twin.estimation.contacts.dynamics import quat_xyzw_to_matrix

    t_s = np.array([r[0] for r in rows])
    motion = MotionInput(
        t_s=t_s, q_rad=np.array([r[1] for r in rows]), dq_radps=np.array([r[2] for r in rows]),
        tau_nm=np.array([r[3] for r in rows]), R_world_head=quat_xyzw_to_matrix(np.array([r[4] for r in rows])),
        w_world_radps=np.array([r[5] for r in rows]), v_world_mps=np.array([r[6] for r in rows]),
    )
    return motion, np.array(push_pts), np.array(pushed)
