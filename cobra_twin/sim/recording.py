"""What a twin run returns (``SimRun``) and the recorder that fills it during the run.

Tables (pandas, one row per record sample, ``t_s`` seconds since the start):

- ``head``: t_s, x_m y_m z_m, qx qy qz qw (head frame = head centre, world), vx_mps vy_mps
  vz_mps, wx_radps wy_radps wz_radps (world frame).
- ``links``: per link ``NN`` = 00 (head) .. 11 (tail): x_NN_m y_NN_m z_NN_m of the link
  CENTRE (its centre of mass) and qx_NN qy_NN qz_NN qw_NN of the link frame (world).
- ``joints``: q_JJ_rad, dq_JJ_radps (state at the start of the step), tau_JJ_nm (torque
  applied during the step), qcmd_JJ_rad (goal), JJ = 01 .. 11.
- ``contacts``: fn_NN_n (normal force of the ground on link NN, summed over its PyBullet
  contact points after the previous step), contact_NN (bool: fn_NN_n > 0.01 N).
- ``power``: p_mech_w (sum_j tau_j dq_j, signed), p_mech_abs_w (sum_j |tau_j dq_j|),
  p_elec_w (servo model's electrical input, no regeneration), each the mean over the
  record interval that starts at t_s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import chain
from typing import Any

import numpy as np
import pandas as pd
import pybullet as p
from numpy.typing import NDArray

from cobra_twin.contract import NOMINAL_PACK_VOLTAGE_V
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import CobraSpec

CONTACT_FORCE_THRESHOLD_N = 0.01
#: Steps the record-interval power means are computed over at a time (rounded to whole intervals).
POWER_BLOCK_STEPS = 8192


@dataclass(frozen=True)
class SimRun:
    """One twin run (see module doc for the tables' columns)."""

    t_s: NDArray[np.float64]
    head: pd.DataFrame
    links: pd.DataFrame
    joints: pd.DataFrame
    contacts: pd.DataFrame
    power: pd.DataFrame
    gait: Any
    terrain: dict[str, Any]
    seed: int
    spec: CobraSpec
    config: Any
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def gait_name(self) -> str:
        return str(getattr(self.gait, "name", type(self.gait).__name__))

    @property
    def terrain_name(self) -> str:
        return str(self.terrain.get("terrain", ""))

    @property
    def freq_hz(self) -> float:
        return float(getattr(self.gait, "freq_hz", 0.0) or 0.0)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if self.t_s.size else 0.0


class Recorder:
    """Preallocated buffers filled by the twin's loop (one per run, not shared)."""

    def __init__(self, spec: CobraSpec, n_steps: int, every: int, dt_s: float) -> None:
        self.spec = spec
        self.every = every
        self.dt_s = dt_s
        nj, nl = spec.n_joints, spec.n_modules
        n_rec = (n_steps + every - 1) // every
        self.q = np.full((n_steps, nj), np.nan)
        self.dq = np.full((n_steps, nj), np.nan)
        self.tau = np.full((n_steps, nj), np.nan)
        self.head = np.zeros((n_rec, 13))
        self.link_pos = np.zeros((n_rec, nl, 3))
        self.link_quat = np.zeros((n_rec, nl, 4))
        self._link_pos_rows = self.link_pos.reshape(n_rec, nl * 3)  # views: a sample writes one row
        self._link_quat_rows = self.link_quat.reshape(n_rec, nl * 4)
        self.fn = np.zeros((n_rec, nl))

    def joint_step(self, i: int, q: NDArray[np.float64], dq: NDArray[np.float64],
                   tau: NDArray[np.float64]) -> None:
        self.q[i] = q
        self.dq[i] = dq
        self.tau[i] = tau

    def sample(self, i: int, cid: int, robot: int, ground: int, links: list[int]) -> None:
        # Every rec.every steps: the rows are filled from flat tuples (one conversion per
        # table row, no nested list per link), into (n_rec, 3 L) / (n_rec, 4 L) views.
        k = i // self.every
        pos, orn = p.getBasePositionAndOrientation(robot, physicsClientId=cid)
        v, w = p.getBaseVelocity(robot, physicsClientId=cid)
        self.head[k] = pos + orn + v + w
        ls = p.getLinkStates(robot, links, physicsClientId=cid)
        self._link_pos_rows[k] = pos + tuple(chain.from_iterable([s[0] for s in ls]))
        self._link_quat_rows[k] = orn + tuple(chain.from_iterable([s[1] for s in ls]))
        fn = self.fn[k]
        for c in p.getContactPoints(bodyA=robot, bodyB=ground, physicsClientId=cid):
            fn[c[3] + 1] += c[9]

    def finish(self, *, gait: Any, terrain: Any, config: Any, spec: CobraSpec,
               servo_model: ServoModel, info: dict[str, Any],
               qcmd: NDArray[np.float64]) -> SimRun:
        every, n_steps = self.every, self.q.shape[0]
        idx = np.arange(0, n_steps, every)
        t = idx.astype(np.float64) * self.dt_s
        jn = [name.split("_")[1] for name in spec.joint_names]
        ln = [name.split("_")[1] for name in spec.link_names]
        head = pd.DataFrame(self.head, columns=["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw",
                                                "vx_mps", "vy_mps", "vz_mps",
                                                "wx_radps", "wy_radps", "wz_radps"])
        head.insert(0, "t_s", t)
        cols: dict[str, NDArray[np.float64]] = {"t_s": t}
        for a, axis in enumerate("xyz"):
            for j, n in enumerate(ln):
                cols[f"{axis}_{n}_m"] = self.link_pos[:, j, a]
        for a, comp in enumerate(("qx", "qy", "qz", "qw")):
            for j, n in enumerate(ln):
                cols[f"{comp}_{n}"] = self.link_quat[:, j, a]
        links = pd.DataFrame(cols)
        jc: dict[str, NDArray[np.float64]] = {"t_s": t}
        for name, arr, unit in (("q", self.q, "rad"), ("dq", self.dq, "radps"),
                                ("tau", self.tau, "nm"), ("qcmd", qcmd, "rad")):
            for j, n in enumerate(jn):
                jc[f"{name}_{n}_{unit}"] = arr[idx, j]
        joints = pd.DataFrame(jc)
        cc: dict[str, Any] = {"t_s": t}
        for j, n in enumerate(ln):
            cc[f"fn_{n}_n"] = self.fn[:, j]
        for j, n in enumerate(ln):
            cc[f"contact_{n}"] = self.fn[:, j] > CONTACT_FORCE_THRESHOLD_N
        contacts = pd.DataFrame(cc)
        power = self._power(t, servo_model, getattr(config, "v_bus_v", NOMINAL_PACK_VOLTAGE_V))
        return SimRun(t_s=t, head=head, links=links, joints=joints, contacts=contacts,
                      power=power, gait=gait, terrain=terrain.info(), seed=int(info.get("seed", 0)),
                      spec=spec, config=config, info=info)

    def _power(self, t: NDArray[np.float64], servo_model: ServoModel, v_bus_v: float) -> pd.DataFrame:
        """Per record interval, the mean of the per-step powers (see the module doc).

        Computed a block of whole record intervals at a time (:data:`POWER_BLOCK_STEPS`
        steps): the per-step, per-joint temporaries of the servo model stay a block long
        instead of the run's length; every value is the same as over the whole run at once.
        """
        every, n = self.every, self.q.shape[0]
        block = max(POWER_BLOCK_STEPS // every, 1) * every
        parts = [self._power_block(a, min(a + block, n), servo_model, v_bus_v) for a in range(0, n, block)]
        cols = np.concatenate(parts, axis=0) if parts else np.zeros((0, 3))
        return pd.DataFrame({"t_s": t, "p_mech_w": cols[:, 0], "p_mech_abs_w": cols[:, 1], "p_elec_w": cols[:, 2]})

    def _power_block(self, a: int, b: int, servo_model: ServoModel, v_bus_v: float) -> NDArray[np.float64]:
        """(K, 3) interval means of p_mech, p_mech_abs, p_elec over steps [a, b) (``a`` starts an interval)."""
        every = self.every
        tau, dq = self.tau[a:b], self.dq[a:b]
        pj = tau * dq
        pad = (-(b - a)) % every

        def interval_mean(x: NDArray[np.float64]) -> NDArray[np.float64]:
            xp = np.concatenate([x, np.full(pad, np.nan)])
            result: NDArray[np.float64] = np.nanmean(xp.reshape(-1, every), axis=1)
            return result

        return np.stack([interval_mean(pj.sum(axis=1)), interval_mean(np.abs(pj).sum(axis=1)),
                         interval_mean(servo_model.electrical_power_w(tau, dq, v_bus_v).sum(axis=1))], axis=1)
