"""The run: one typed view of a locomotion run that a field log and a twin run both provide.

Hardware and twin are measured by the same code (``segment``, ``cycles``, ``compare``) or a
comparison of the two means nothing; so both sides are first put into a :class:`Run`:

- one time base, the joint-state stamps: int64 ns on the log's clock, with the run's
  absolute origin ``t0_ns`` (the twin's runs start at a chosen epoch stamp);
- joint angles, rates, commands, torques and currents, (N, J), and the pack voltage (N,);
- the head pose (position, xyzw quaternion, world frame, z up) and its source;
- the whole-body centre of mass (N, 3): exact in the twin, from the head pose and the joint
  encoders through the robot's kinematics on hardware (:func:`com_from_kinematics`).

Optional signals are ``None`` when the source lacks them; the stages that need them say so.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import LocomotionError
from cobra_twin.model.kinematics import link_centres, link_poses, pose_matrix
from cobra_twin.model.spec import CobraSpec

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Run:
    """One locomotion run on one time base (see the module docstring).

    Attributes
    ----------
    name : the trial id or the twin run's label.
    t_ns : (N,) int64, strictly increasing, ns on the log's clock.
    t0_ns : the run's absolute origin (first stamp of the log), ns since the Unix epoch.
    q_rad, dq_radps : (N, J) joint angles (rad) and rates (rad/s), joint_01 first.
    qcmd_rad : (N, J) commanded joint angles, rad, or None.
    tau_nm : (N, J) joint torques, N m (from the current through the servo model on
        hardware, applied torque in the twin), or None.
    i_a : (N, J) servo currents, A, or None.
    v_pack_v : (N,) pack voltage, V, or None (nominal assumed by the energy stage).
    head_p_m : (N, 3) head position, world frame, m.
    head_quat_xyzw : (N, 4) head orientation (head -> world).
    com_m : (N, 3) whole-body centre of mass, world frame, m.
    link_p_m : (N, L, 3) link centres, world frame, m (the body-axis heading is taken from it).
    pose_source : what gave the head pose (``mocap``, ``estimate``, ``twin``, ...).
    com_source : ``exact`` (twin) or ``kinematics`` (head pose + encoders).
    mass_kg : the robot's total mass, kg.
    spec_source : which robot description the masses and geometry came from.
    """

    name: str
    t_ns: NDArray[np.int64]
    t0_ns: int
    q_rad: F64
    dq_radps: F64
    qcmd_rad: F64 | None
    tau_nm: F64 | None
    i_a: F64 | None
    v_pack_v: F64 | None
    head_p_m: F64
    head_quat_xyzw: F64
    com_m: F64
    link_p_m: F64
    pose_source: str
    com_source: str
    mass_kg: float
    spec_source: str = "built-in COBRA spec"
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        n = len(self.t_ns)
        if n < 2:
            raise LocomotionError(f"run {self.name}: {n} samples; a run needs at least 2")
        if np.any(np.diff(self.t_ns) <= 0):
            raise LocomotionError(f"run {self.name}: stamps are not strictly increasing; sort and "
                                  f"de-duplicate them first")
        j = self.q_rad.shape[1] if self.q_rad.ndim == 2 else -1
        shapes = {"q_rad": (self.q_rad, (n, j)), "dq_radps": (self.dq_radps, (n, j)),
                  "qcmd_rad": (self.qcmd_rad, (n, j)), "tau_nm": (self.tau_nm, (n, j)),
                  "i_a": (self.i_a, (n, j)), "v_pack_v": (self.v_pack_v, (n,)),
                  "head_p_m": (self.head_p_m, (n, 3)), "head_quat_xyzw": (self.head_quat_xyzw, (n, 4)),
                  "com_m": (self.com_m, (n, 3))}
        for name, (arr, want) in shapes.items():
            if arr is not None and arr.shape != want:
                raise LocomotionError(f"run {self.name}: {name} has shape {arr.shape}, expected {want}")
        if self.link_p_m.shape[0] != n or self.link_p_m.shape[2:] != (3,):
            raise LocomotionError(f"run {self.name}: link_p_m has shape {self.link_p_m.shape}, "
                                  f"expected ({n}, L, 3)")

    @property
    def n_joints(self) -> int:
        return int(self.q_rad.shape[1])

    @property
    def t_s(self) -> F64:
        """(N,) seconds since ``t0_ns``."""
        result: F64 = (self.t_ns - self.t0_ns).astype(np.float64) * 1e-9
        return result

    @property
    def duration_s(self) -> float:
        return float(self.t_ns[-1] - self.t_ns[0]) * 1e-9


def interp_columns(t: NDArray[np.floating], t_from: NDArray[np.floating], values: F64) -> F64:
    """Each column of ``values`` (N, K), sampled at ``t_from`` (N,), linearly at ``t`` (M,) -> (M, K)
    (C order), each column interpolated straight into the result (no column list beside it)."""
    out: F64 = np.empty((np.size(t), values.shape[1]), np.float64)
    for k in range(values.shape[1]):
        out[:, k] = np.interp(t, t_from, values[:, k])
    return out


#: samples the kinematics of :func:`com_from_kinematics` are computed for at a time: the
#: (n, L, 4, 4) link poses then stay a block long (1.5 MB) instead of the run's length
KINEMATICS_BLOCK = 1024


def com_from_kinematics(spec: CobraSpec, q_rad: F64, head_p_m: F64, head_quat_xyzw: F64,
                        block: int = KINEMATICS_BLOCK) -> tuple[F64, F64]:
    """Whole-body centre of mass and link centres from the head pose and the joint angles.

    Parameters
    ----------
    spec : the robot (module masses and lengths).
    q_rad : (N, J) joint angles, rad.
    head_p_m, head_quat_xyzw : (N, 3), (N, 4) head pose in the world.
    block : samples computed at a time (every sample's result is the same at any block size).

    Returns
    -------
    com_m : (N, 3) mass-weighted mean of the link centres, world frame, m.
    link_p_m : (N, L, 3) link centres, world frame, m.
    """
    if block < 1:
        raise LocomotionError(f"kinematics block is {block} samples; it must be >= 1")
    n = len(q_rad)
    m = np.asarray(spec.module_masses_kg, dtype=np.float64)
    weights = m / m.sum()
    com = np.empty((n, 3))
    centres = np.empty((n, spec.n_modules, 3))
    for a in range(0, n, block):
        b = min(a + block, n)
        T = link_poses(spec, q_rad[a:b], pose_matrix(head_p_m[a:b], head_quat_xyzw[a:b]))
        centres[a:b] = link_centres(spec, T)
        com[a:b] = np.einsum("nlk,l->nk", centres[a:b], weights)
    return com, centres
