"""COBRA on level ground in PyBullet, position-servoed through a gait: a small stand-in for the twin.

Independent of ``cobra_twin.sim.twin`` (only the URDF, the gait library and the terrain are
shared), so the detector's tests do not move when the twin does. Contact truth is summed
from PyBullet's contact points per link.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pybullet as p

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.estimation.contacts.dynamics import quat_xyzw_to_matrix
from cobra_twin.estimation.contacts.residual import MotionInput


class SnakeRun(NamedTuple):
    motion: MotionInput
    fn_true_n: np.ndarray  # (N, 12) normal force per link
    z_head_m: np.ndarray
    contacts: list  # per sample: (link, point rel. head origin (3,), force on robot (3,)) averaged over the interval


def simulate_snake(urdf: Path, gait_name: str = "sidewinding", duration_s: float = 4.0,
                   sim_hz: float = 1000.0, log_hz: float = 100.0, seed: int = 0,
                   stiffness_n_per_m: float = 1e4, damping_ns_per_m: float = 1e3) -> SnakeRun:
    from cobra_twin.model.spec import COBRA
    from cobra_twin.sim.gaits import make_gait

    gait = make_gait(gait_name)
    nj = COBRA.n_joints
    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -GRAVITY_MPS2, physicsClientId=cid)
        p.setTimeStep(1.0 / sim_hz, physicsClientId=cid)
        plane = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid), -1,
                                  physicsClientId=cid)
        p.changeDynamics(plane, -1, lateralFriction=0.7, contactStiffness=stiffness_n_per_m / 4,
                         contactDamping=damping_ns_per_m / 4, physicsClientId=cid)
        body = p.loadURDF(str(urdf), [0, 0, COBRA.radius_m], flags=p.URDF_USE_INERTIA_FROM_FILE,
                          physicsClientId=cid)
        for k in range(-1, nj):
            p.changeDynamics(body, k, linearDamping=0.0, angularDamping=0.0, lateralFriction=0.7,
                             physicsClientId=cid)
        p.setJointMotorControlArray(body, list(range(nj)), p.VELOCITY_CONTROL, forces=[0.0] * nj,
                                    physicsClientId=cid)
        every = int(sim_hz / log_hz)
        rows = []
        tau_sum, i_last = np.zeros(nj), 0
        acc: list = []
        contacts: list = []
        for i in range(int(duration_s * sim_hz)):
            t = i / sim_hz
            js = p.getJointStates(body, list(range(nj)), physicsClientId=cid)
            q = np.array([s[0] for s in js])
            dq = np.array([s[1] for s in js])
            tau_sum += np.array([s[3] for s in js])  # torque the motor applied over the last step
            if i > 0:
                pos_b = np.array(p.getBasePositionAndOrientation(body, physicsClientId=cid)[0])
                for c in p.getContactPoints(body, plane, physicsClientId=cid):
                    f = c[9] * np.array(c[7]) + c[10] * np.array(c[11]) + c[12] * np.array(c[13])
                    acc.append((c[3] + 1, np.array(c[5]) - pos_b, f))
            if i % every == 0:
                tau = tau_sum / max(i - i_last, 1)
                n_acc = max(i - i_last, 1)
                contacts.append([(k, x, f / n_acc) for k, x, f in acc])
                acc = []
                tau_sum, i_last = np.zeros(nj), i
                pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
                v, w = p.getBaseVelocity(body, physicsClientId=cid)
                fn = np.zeros(nj + 1)
                for c in p.getContactPoints(body, plane, physicsClientId=cid):
                    fn[c[3] + 1] += c[9]
                rows.append((t, q, dq, tau, orn, w, v, fn, pos[2]))
            p.setJointMotorControlArray(body, list(range(nj)), p.POSITION_CONTROL,
                                        targetPositions=gait.targets(np.array([t]))[0].tolist(),
                                        forces=[COBRA.tau_peak_nm] * nj, physicsClientId=cid)
            p.stepSimulation(physicsClientId=cid)
    finally:
        p.disconnect(physicsClientId=cid)
    col = lambda j: np.array([r[j] for r in rows])  # noqa: E731
    motion = MotionInput(t_s=col(0), q_rad=col(1), dq_radps=col(2), tau_nm=col(3),
                         R_world_head=quat_xyzw_to_matrix(col(4)), w_world_radps=col(5),
                         v_world_mps=col(6))
    return SnakeRun(motion, col(7), col(8), contacts)
