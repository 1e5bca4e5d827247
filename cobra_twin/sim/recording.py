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

The twin's loop fills a recorder a block of steps at a time (:data:`BLOCK_STEPS`): the full-rate
joint state lives one block long, and what is kept of it (the record-rate rows, the interval
power means; for ``sim.run_view.ViewRecorder`` a run view) is taken at each block's end, so a
run's memory is its tables and one block, whatever its length.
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
#: Steps of full-rate state a run holds at a time, rounded down to whole record intervals: the
#: twin's loop fills a block of joint states and torques (and its commands are generated a block
#: at a time), the recorder reduces it to the record-rate rows and the record-interval power
#: means, and the next block reuses the buffers. 8192 steps (8 s at 1 ms) keep the buffers
#: under 1 MB; any size gives the same tables, bit for bit (tests/sim/test_recording_blocks.py).
BLOCK_STEPS = 8192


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


class BlockRecorder:
    """The block buffers the twin's loop fills and the hooks it calls (one recorder per run).

    The loop writes each step's joint state and torque into the block buffers ``q``, ``dq``,
    ``tau`` ((block, n_joints): rad, rad/s, N m), calls :meth:`sample` every ``every`` steps
    (from step 0) and :meth:`end_block` at the end of each block of ``block`` steps (the last
    one may be shorter), after which the buffers are reused. Subclasses keep what they need
    of each block: :class:`Recorder` the twin's tables, ``sim.run_view.ViewRecorder`` a run view.

    Parameters
    ----------
    spec : the robot.
    n_steps : steps of the run.
    every : steps between samples.
    block_steps : steps per block (:data:`BLOCK_STEPS` when None), rounded down to whole
        sample intervals (one at least) and up to no more than the run needs.
    """

    def __init__(self, spec: CobraSpec, n_steps: int, every: int, block_steps: int | None = None) -> None:
        self.spec, self.every, self.n_steps = spec, every, n_steps
        size = BLOCK_STEPS if block_steps is None else int(block_steps)
        self.block = min(max(size // every, 1), (n_steps + every - 1) // every) * every
        nj = spec.n_joints
        self.q = np.full((self.block, nj), np.nan)
        self.dq = np.full((self.block, nj), np.nan)
        self.tau = np.full((self.block, nj), np.nan)
        self._k0 = 0  # the sample index of the block's first sample

    def sample(self, i: int, cid: int, robot: int, ground: int, links: list[int]) -> None:
        """Step ``i`` (a multiple of ``every``): read what the recorder keeps from PyBullet."""
        raise NotImplementedError

    def end_block(self, a: int, qcmd: NDArray[np.float64]) -> bool:
        """Keep what the recorder needs of the block that starts at step ``a`` (its goals ``qcmd``
        (m, n_joints), rad); False if its joint state is not finite (the twin diverged)."""
        m = qcmd.shape[0]
        n = (m + self.every - 1) // self.every
        self._reduce(slice(self._k0, self._k0 + n), self.q[:m], self.dq[:m], self.tau[:m], qcmd)
        self._k0 += n
        return bool(np.all(np.isfinite(self.q[:m])))

    def _reduce(self, rows: slice, q: NDArray[np.float64], dq: NDArray[np.float64], tau: NDArray[np.float64],
                qcmd: NDArray[np.float64]) -> None:
        """A block's steps (m, n_joints) each, whose samples are ``rows`` of the run's."""
        raise NotImplementedError


def read_contact_forces(cid: int, robot: int, ground: int, fn: NDArray[np.float64]) -> None:
    """Add the ground's normal force on each link (N, summed over its contact points) to ``fn`` (L,)."""
    for c in p.getContactPoints(bodyA=robot, bodyB=ground, physicsClientId=cid):
        fn[c[3] + 1] += c[9]


class Recorder(BlockRecorder):
    """The twin's tables (:class:`SimRun`), filled a block of steps at a time.

    The record-rate tables are kept in the layout of the frames :meth:`finish` builds over
    them (one (n_columns, n_records) array per table, no copy): the run holds its tables and
    one block of full-rate state, not every step of the run.

    Parameters
    ----------
    spec, n_steps, every, block_steps : as :class:`BlockRecorder` (``every``: steps per record interval).
    dt_s : physics step, s.
    servo_model, v_bus_v : the servo model and pack voltage (V) of the electrical power.
    """

    def __init__(self, spec: CobraSpec, n_steps: int, every: int, dt_s: float, servo_model: ServoModel,
                 v_bus_v: float = NOMINAL_PACK_VOLTAGE_V, block_steps: int | None = None) -> None:
        super().__init__(spec, n_steps, every, block_steps)
        self.dt_s, self.servo_model, self.v_bus_v = dt_s, servo_model, float(v_bus_v)
        nj, nl = spec.n_joints, spec.n_modules
        rows = self.block // every
        self._head_rows = np.zeros((rows, 13))  # one record sample a row, as PyBullet gives it
        self._pos_rows = np.zeros((rows, nl * 3))  # link-major: x y z of link 00, of link 01, ...
        self._quat_rows = np.zeros((rows, nl * 4))
        self._fn_rows = np.zeros((rows, nl))
        self.t_s = np.arange(0, n_steps, every).astype(np.float64) * dt_s
        n_rec = self.t_s.size
        self._head = np.empty((14, n_rec))  # t_s, x y z, qx qy qz qw, v, w
        self._links = np.empty((1 + 7 * nl, n_rec))  # t_s, x_NN.., y_NN.., z_NN.., qx_NN.. qw_NN..
        self._joints = np.empty((1 + 4 * nj, n_rec))  # t_s, q_JJ.., dq_JJ.., tau_JJ.., qcmd_JJ..
        self._fn = np.empty((nl, n_rec))
        self._power = np.empty((4, n_rec))  # t_s, p_mech, p_mech_abs, p_elec
        for table in (self._head, self._links, self._joints, self._power):
            table[0] = self.t_s

    def sample(self, i: int, cid: int, robot: int, ground: int, links: list[int]) -> None:
        # Every rec.every steps: the rows are filled from flat tuples (one conversion per
        # table row, no nested list per link), into the block's (rows, 3 L) / (rows, 4 L) buffers.
        k = i // self.every - self._k0
        pos, orn = p.getBasePositionAndOrientation(robot, physicsClientId=cid)
        v, w = p.getBaseVelocity(robot, physicsClientId=cid)
        self._head_rows[k] = pos + orn + v + w
        ls = p.getLinkStates(robot, links, physicsClientId=cid)
        self._pos_rows[k] = pos + tuple(chain.from_iterable([s[0] for s in ls]))
        self._quat_rows[k] = orn + tuple(chain.from_iterable([s[1] for s in ls]))
        read_contact_forces(cid, robot, ground, self._fn_rows[k])

    def _reduce(self, rows: slice, q: NDArray[np.float64], dq: NDArray[np.float64], tau: NDArray[np.float64],
                qcmd: NDArray[np.float64]) -> None:
        every, nj, nl = self.every, self.spec.n_joints, self.spec.n_modules
        n = rows.stop - rows.start
        self._head[1:, rows] = self._head_rows[:n].T
        self._links[1:1 + 3 * nl, rows] = self._pos_rows[:n].reshape(n, nl, 3).transpose(2, 1, 0).reshape(3 * nl, n)
        self._links[1 + 3 * nl:, rows] = self._quat_rows[:n].reshape(n, nl, 4).transpose(2, 1, 0).reshape(4 * nl, n)
        self._fn[:, rows] = self._fn_rows[:n].T
        for c, x in enumerate((q, dq, tau, qcmd)):
            self._joints[1 + c * nj:1 + (c + 1) * nj, rows] = x[::every].T
        self._power[1:, rows] = self._power_block(tau, dq).T
        self._fn_rows[:] = 0.0

    def finish(self, *, gait: Any, terrain: Any, config: Any, spec: CobraSpec, info: dict[str, Any]) -> SimRun:
        """The run: frames over the record-rate tables (see the module doc for the columns)."""
        t = self.t_s
        jn = [name.split("_")[1] for name in spec.joint_names]
        ln = [name.split("_")[1] for name in spec.link_names]
        head = _frame(self._head, ["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw", "vx_mps", "vy_mps", "vz_mps",
                                   "wx_radps", "wy_radps", "wz_radps"])
        links = _frame(self._links, [f"{axis}_{n}_m" for axis in "xyz" for n in ln]
                       + [f"{comp}_{n}" for comp in ("qx", "qy", "qz", "qw") for n in ln])
        joints = _frame(self._joints, [f"{name}_{n}_{unit}" for name, unit in
                                       (("q", "rad"), ("dq", "radps"), ("tau", "nm"), ("qcmd", "rad")) for n in jn])
        cc: dict[str, Any] = {"t_s": t}
        for j, n in enumerate(ln):
            cc[f"fn_{n}_n"] = self._fn[j]
        for j, n in enumerate(ln):
            cc[f"contact_{n}"] = self._fn[j] > CONTACT_FORCE_THRESHOLD_N
        contacts = pd.DataFrame(cc)
        power = _frame(self._power, ["p_mech_w", "p_mech_abs_w", "p_elec_w"])
        return SimRun(t_s=t, head=head, links=links, joints=joints, contacts=contacts,
                      power=power, gait=gait, terrain=terrain.info(), seed=int(info.get("seed", 0)),
                      spec=spec, config=config, info=info)

    def _power_block(self, tau: NDArray[np.float64], dq: NDArray[np.float64]) -> NDArray[np.float64]:
        """(K, 3) record-interval means of p_mech, p_mech_abs, p_elec over a block's steps (its
        first step starts an interval; a last, partial interval is the mean of the steps it has)."""
        every = self.every
        pj = tau * dq
        pad = (-tau.shape[0]) % every

        def interval_mean(x: NDArray[np.float64]) -> NDArray[np.float64]:
            xp = np.concatenate([x, np.full(pad, np.nan)])
            result: NDArray[np.float64] = np.nanmean(xp.reshape(-1, every), axis=1)
            return result

        p_elec = self.servo_model.electrical_power_w(tau, dq, self.v_bus_v)
        return np.stack([interval_mean(pj.sum(axis=1)), interval_mean(np.abs(pj).sum(axis=1)),
                         interval_mean(p_elec.sum(axis=1))], axis=1)


def _frame(table: NDArray[np.float64], columns: list[str]) -> pd.DataFrame:
    """A frame over ``table`` (1 + K, N): its row 0 as ``t_s``, the others as ``columns``, not copied."""
    return pd.DataFrame(table.T, columns=["t_s", *columns], copy=False)
