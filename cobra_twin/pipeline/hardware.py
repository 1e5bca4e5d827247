"""A field log as the shared run model: the Trial's joint tables plus a head track -> :class:`Run`.

The time base is the log's ``/joint_states`` stamps (the servo bus, 100 Hz): the commands,
the pack voltage and the head pose are interpolated onto it (positions linearly, attitude
by spherical interpolation). The centre of mass comes from the head pose and the joint
encoders through the robot's kinematics (``model.kinematics``) with the module masses of
the robot description in use. Only the span that the head track covers is kept.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from cobra_twin.errors import LocomotionError, MissingRoleError
from cobra_twin.estimation.trajectory import Trajectory
from cobra_twin.ingest import Trial
from cobra_twin.locomotion import Run, com_from_kinematics, interp_columns
from cobra_twin.model.spec import CobraSpec

F64 = NDArray[np.float64]


def _joint_block(table: pd.DataFrame, prefix: str, unit: str, n: int) -> F64 | None:
    names = [f"{prefix}_{k:02d}_{unit}" for k in range(1, n + 1)]
    if any(c not in table.columns for c in names):
        return None
    out: F64 = table[names].to_numpy(np.float64)
    return out


def _commands(trial: Trial, t_ns: NDArray[np.int64], n: int) -> F64 | None:
    try:
        cmd = trial.samples("joint_commands")
    except MissingRoleError:
        return None
    block = _joint_block(cmd, "qcmd", "rad", n)
    if block is None or len(cmd) < 2:
        return None
    return interp_columns(t_ns.astype(np.float64), cmd["t_ns"].to_numpy(np.float64), block)


def _voltage(trial: Trial, t_ns: NDArray[np.int64]) -> F64 | None:
    try:
        bat = trial.samples("battery")
    except MissingRoleError:
        return None
    bat = bat[np.isfinite(bat["voltage_v"].to_numpy(np.float64))]
    if not len(bat):
        return None
    v: F64 = np.interp(t_ns.astype(np.float64), bat["t_ns"].to_numpy(np.float64),
                       bat["voltage_v"].to_numpy(np.float64))
    return v


def hardware_run(trial: Trial, head: Trajectory, pose_source: str, spec: CobraSpec,
                 spec_source: str = "built-in COBRA spec") -> Run:
    """The trial on the shared run model, with the head pose from ``head``.

    Parameters
    ----------
    trial : the ingested log (needs ``joint_states`` with angles and rates).
    head : the head track on the log's clock (``t_s`` absolute seconds), world frame.
    pose_source : what gave ``head`` (``mocap``, ``estimate``).
    spec : the robot: joint count, module masses and lengths.

    Raises
    ------
    MissingRoleError if the log has no joint states; LocomotionError if the head track
    and the joint states do not overlap.
    """
    n = spec.n_joints
    js = trial.samples("joint_states")
    q = _joint_block(js, "q", "rad", n)
    dq = _joint_block(js, "dq", "radps", n)
    if q is None or dq is None:
        raise MissingRoleError(f"{trial.source}: joint_states lack angles or rates of the {n} joints "
                               f"(columns q_XX_rad, dq_XX_radps)")
    t_all = js["t_ns"].to_numpy(np.int64)
    t_head_ns = np.rint(np.asarray(head.t_s) * 1e9).astype(np.int64)
    keep = (t_all >= t_head_ns[0]) & (t_all <= t_head_ns[-1])
    keep &= np.isfinite(q).all(axis=1) & np.isfinite(dq).all(axis=1)
    if np.count_nonzero(keep) < 2:
        raise LocomotionError(f"{trial.source}: the {pose_source} head track and the joint states do not "
                              f"overlap in time")
    t_ns = t_all[keep]
    t_rel = (t_ns - t_head_ns[0]).astype(np.float64) * 1e-9
    th_rel = (t_head_ns - t_head_ns[0]).astype(np.float64) * 1e-9
    p = interp_columns(t_rel, th_rel, head.p_xyz_m)
    quat = Slerp(th_rel, Rotation.from_quat(head.quat_xyzw))(t_rel).as_quat()
    com, links = com_from_kinematics(spec, q[keep], p, quat)
    tau = _joint_block(js, "tau", "nm", n)
    i_a = _joint_block(js, "i", "a", n)
    return Run(name=str(trial.metadata.get("trial_id", trial.source)), t_ns=t_ns, t0_ns=int(t_all[0]),
               q_rad=q[keep], dq_radps=dq[keep], qcmd_rad=_commands(trial, t_ns, n),
               tau_nm=None if tau is None else tau[keep], i_a=None if i_a is None else i_a[keep],
               v_pack_v=_voltage(trial, t_ns), head_p_m=p, head_quat_xyzw=quat, com_m=com, link_p_m=links,
               pose_source=pose_source, com_source="kinematics", mass_kg=spec.total_mass_kg,
               spec_source=spec_source)
