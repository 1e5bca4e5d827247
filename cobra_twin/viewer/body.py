"""The robot's links as capsules posed from joint angles and the head pose (``model.kinematics``).

Each module is drawn as a capsule of the shell's radius whose whole length (caps included)
is the module length: the segment between the caps' centres is ``L - 2 r`` long, on the
link's body axis (link frame x, toward the head), centred on the link centre. A rerun
capsule runs from its translation along its own +z, so each instance is posed by the link's
rotation times a +90 deg turn about y (which takes z onto the body axis x), starting at the
rear cap's centre.

Contacts are drawn as points under the links: the link centre moved down (world -z) by the
shell radius, the lowest point of a round shell lying on level ground.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ReportError
from cobra_twin.locomotion.run import Run
from cobra_twin.model.kinematics import (
    centre_offset_m,
    link_poses,
    matrix_from_quat_xyzw,
    pose_matrix,
    quat_xyzw_from_matrix,
)
from cobra_twin.model.spec import COBRA, CobraSpec

F64 = NDArray[np.float64]

# rotation (about +y, +90 deg) taking a capsule's own +z onto the link's body axis +x
_Z_TO_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


class CapsulePoses(NamedTuple):
    """Capsule instances for every sample of a run.

    Attributes
    ----------
    start_m : (N, L, 3) world position of each capsule's rear cap centre, m.
    quat_xyzw : (N, L, 4) orientation of each capsule (capsule frame -> world), xyzw.
    centre_m : (N, L, 3) link centres, world frame, m (as the kinematics places them).
    segment_m : length between the caps' centres, m (the same for every link).
    radius_m : shell radius, m.
    """

    start_m: F64
    quat_xyzw: F64
    centre_m: F64
    segment_m: float
    radius_m: float


def check_drawable(run: Run, spec: CobraSpec) -> None:
    """Refuse a run whose chain is not ``spec``'s (the capsules take their sizes from it).

    Raises
    ------
    ReportError
        The run's link or joint count differs from the robot description's.
    """
    check_chain(run.name, int(run.link_p_m.shape[1]), run.n_joints, spec)


def check_chain(name: str, n_links: int, n_joints: int, spec: CobraSpec) -> None:
    """:func:`check_drawable` of a run known by its name and counts alone."""
    if n_links != spec.n_modules or n_joints != spec.n_joints:
        raise ReportError(f"run {name}: {n_links} links and {n_joints} joints, but the robot "
                          f"description has {spec.n_modules} modules and {spec.n_joints} joints; "
                          f"draw it with the spec it was recorded with")


def capsule_poses(run: Run, spec: CobraSpec = COBRA, rows: slice = slice(None)) -> CapsulePoses:
    """Every link of ``run`` as a capsule, at the samples ``rows`` (default every sample; see the
    module docstring). The link frames take 128 B per link and sample: a recording poses a long
    run a window of rows at a time.

    Parameters
    ----------
    run : joint angles (N, J) and head pose (N, 3) + (N, 4) in the world frame.
    spec : module length and radius; its chain must be the run's.
    rows : the samples posed (the arrays returned have ``len(range(N)[rows])`` rows).
    """
    check_drawable(run, spec)
    return capsules_at(run.q_rad[rows], run.head_p_m[rows], run.head_quat_xyzw[rows], spec)


def capsules_at(q_rad: F64, head_p_m: F64, head_quat_xyzw: F64, spec: CobraSpec = COBRA) -> CapsulePoses:
    """The capsules of :func:`capsule_poses` from joint angles (n, J) and the head pose (n, 3),
    (n, 4) xyzw in the world, the chain being ``spec``'s (checked by the caller)."""
    sp = spec
    T = link_poses(sp, q_rad, pose_matrix(head_p_m, head_quat_xyzw))  # (n, L, 4, 4)
    R = T[..., :3, :3]
    axis = R[..., :, 0]  # body axis in the world
    off = np.array([centre_offset_m(sp, i) for i in range(sp.n_modules)])
    centre = T[..., :3, 3] + axis * off[:, None]
    half = max(sp.module_length_m / 2.0 - sp.radius_m, 0.0)
    start = centre - axis * half
    quat = quat_xyzw_from_matrix(R @ _Z_TO_X)
    return CapsulePoses(start, quat, centre, 2.0 * half, sp.radius_m)


def points_under(centre_m: F64, radius_m: float) -> F64:
    """(..., 3) the points a radius below the link centres ``centre_m`` (..., 3), world z up."""
    out: F64 = centre_m - np.array([0.0, 0.0, radius_m])
    return out


def nearest_rows(t_ns: NDArray[np.int64], at_ns: NDArray[np.int64]) -> NDArray[np.intp]:
    """Index into ``t_ns`` (sorted) of the sample nearest each stamp of ``at_ns``."""
    hi = np.clip(np.searchsorted(t_ns, at_ns), 1, len(t_ns) - 1)
    lo = hi - 1
    pick: NDArray[np.intp] = np.where(np.abs(at_ns - t_ns[lo]) <= np.abs(t_ns[hi] - at_ns), lo, hi)
    return pick


def _heading_rad(quat_xyzw: F64) -> float:
    R = matrix_from_quat_xyzw(quat_xyzw)
    return float(np.arctan2(R[1, 0], R[0, 0]))


def aligned_at_start(p_m: F64, quat_xyzw: F64, ref_p_m: F64, ref_quat_xyzw: F64) -> F64:
    """A head path (N, 3) moved so that its first pose sits on a reference's first pose.

    A head source without a shared world frame (the robot's own estimate starts at its own
    origin and heading) is turned about z by the difference of the two initial headings and
    shifted onto the reference's first position, so it can be drawn beside the reference.
    """
    turn = _heading_rad(ref_quat_xyzw[0]) - _heading_rad(quat_xyzw[0])
    c, s = np.cos(turn), np.sin(turn)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out: F64 = (p_m - p_m[0]) @ Rz.T + ref_p_m[0]
    return out
