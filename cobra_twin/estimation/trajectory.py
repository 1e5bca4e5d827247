"""A pose trajectory as plain arrays (the estimator's output and evaluation's input), TUM I/O.

The one place that reorders quaternions for evo is :func:`to_evo` / :func:`from_evo`
(evo stores ``wxyz``; cobra_twin stores ``xyzw`` like ROS).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import EstimationError


@dataclass(frozen=True)
class Trajectory:
    """Timed poses of one body in one world frame.

    Attributes
    ----------
    t_s : (N,) float64
        Stamps in seconds (absolute log time in seconds, or seconds since start).
    p_xyz_m : (N, 3) float64
        Positions of the body in the world frame, m.
    quat_xyzw : (N, 4) float64
        Orientation of the body in the world frame (body -> world), unit quaternions.
    name : str
        Label used in plots and evo results.
    """

    t_s: NDArray[np.float64]
    p_xyz_m: NDArray[np.float64]
    quat_xyzw: NDArray[np.float64]
    name: str = "trajectory"

    def __post_init__(self) -> None:
        n = len(self.t_s)
        if self.p_xyz_m.shape != (n, 3) or self.quat_xyzw.shape != (n, 4):
            raise EstimationError(
                f"trajectory {self.name!r}: shapes t_s {np.shape(self.t_s)}, p_xyz_m "
                f"{np.shape(self.p_xyz_m)}, quat_xyzw {np.shape(self.quat_xyzw)} disagree; "
                "expected (N,), (N, 3), (N, 4)"
            )

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def path_length_m(self) -> float:
        """Arc length of the position track, m."""
        if len(self) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.p_xyz_m, axis=0), axis=1).sum())

    def shifted(self, dt_s: float) -> Trajectory:
        """A copy with ``dt_s`` added to every stamp."""
        return Trajectory(self.t_s + dt_s, self.p_xyz_m, self.quat_xyzw, self.name)

    @classmethod
    def from_table(cls, table: pd.DataFrame, name: str = "trajectory") -> Trajectory:
        """Build from a pose table with ``t_ns`` (or ``t_s``) and ``x_m y_m z_m qx qy qz qw``."""
        missing = [c for c in ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw") if c not in table]
        if missing:
            raise EstimationError(
                f"pose table for {name!r} lacks columns {missing}; it needs t_ns, x_m, y_m, "
                "z_m, qx, qy, qz, qw"
            )
        if "t_ns" in table:
            t_s = table["t_ns"].to_numpy(np.int64) * 1e-9
        elif "t_s" in table:
            t_s = table["t_s"].to_numpy(np.float64)
        else:
            raise EstimationError(f"pose table for {name!r} has neither t_ns nor t_s")
        p = table[["x_m", "y_m", "z_m"]].to_numpy(np.float64)
        q = table[["qx", "qy", "qz", "qw"]].to_numpy(np.float64)
        return cls(np.asarray(t_s, np.float64), p, q, name)


#: evo's threshold on a quaternion's squared norm below which its matrix is the identity
_EVO_EPS = np.finfo(float).eps * 4.0


def evo_poses_se3(quat_wxyz: NDArray[np.float64], p_xyz_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N, 4, 4) SE(3) matrices of (N, 4) wxyz quaternions and (N, 3) positions, m: evo's own
    ``PoseCache.poses_se3`` (``transformations.quaternion_matrix`` per pose), bit for bit, in a
    few whole-array operations instead of some 10 us of numpy calls per pose.

    Each step is evo's: the squared norm ``n`` by ``np.dot`` of each quaternion with itself, as
    evo takes it (one call per pose, about 1 us: a plain sum of squares differs in the last bit
    for about one quaternion in four, and a batched ``matmul`` depends on the rows' memory
    alignment), the quaternion scaled by ``sqrt(2 / n)``, its outer product, then each entry as
    evo forms it (``1 - a - b``, ``a - b``, ``a + b``); a quaternion with ``n`` below evo's
    epsilon gives the identity rotation, as in evo.
    """
    q = np.ascontiguousarray(quat_wxyz, dtype=np.float64)
    n = np.fromiter((np.dot(x, x) for x in q), np.float64, q.shape[0])
    tiny = n < _EVO_EPS
    w = q * np.sqrt(2.0 / np.where(tiny, 1.0, n))[:, None]
    o = w[:, :, None] * w[:, None, :]
    T = np.zeros((q.shape[0], 4, 4))
    T[:, 0, 0] = 1.0 - o[:, 2, 2] - o[:, 3, 3]
    T[:, 0, 1] = o[:, 1, 2] - o[:, 3, 0]
    T[:, 0, 2] = o[:, 1, 3] + o[:, 2, 0]
    T[:, 1, 0] = o[:, 1, 2] + o[:, 3, 0]
    T[:, 1, 1] = 1.0 - o[:, 1, 1] - o[:, 3, 3]
    T[:, 1, 2] = o[:, 2, 3] - o[:, 1, 0]
    T[:, 2, 0] = o[:, 1, 3] - o[:, 2, 0]
    T[:, 2, 1] = o[:, 2, 3] + o[:, 1, 0]
    T[:, 2, 2] = 1.0 - o[:, 1, 1] - o[:, 2, 2]
    T[tiny, :3, :3] = np.eye(3)
    T[:, :3, 3] = p_xyz_m
    T[:, 3, 3] = 1.0
    return T


def to_evo(traj: Trajectory) -> Any:  # evo.core.trajectory.PoseTrajectory3D (evo is untyped)
    """Convert to evo's ``PoseTrajectory3D`` (quaternion reordered xyzw -> wxyz here)."""
    from evo.core.trajectory import PoseTrajectory3D

    quat_wxyz = np.roll(traj.quat_xyzw, 1, axis=1)
    evo_traj = PoseTrajectory3D(
        positions_xyz=np.array(traj.p_xyz_m, dtype=np.float64),
        orientations_quat_wxyz=np.array(quat_wxyz, dtype=np.float64),
        timestamps=np.array(traj.t_s, dtype=np.float64),
    )
    evo_traj.name = traj.name
    return evo_traj


def _evo_like(evo_traj: Any, positions: NDArray[np.float64], quat_wxyz: NDArray[np.float64],
              poses: NDArray[np.float64]) -> Any:
    """A ``PoseTrajectory3D`` with ``evo_traj``'s stamps (copied), name and metadata and the given
    positions (N, 3), wxyz quaternions (N, 4) and SE(3) poses (N, 4, 4) (a list of views of them)."""
    from evo.core.trajectory import PoseTrajectory3D

    out = PoseTrajectory3D(positions_xyz=positions, orientations_quat_wxyz=quat_wxyz, poses_se3=list(poses),
                           timestamps=np.array(evo_traj.timestamps, dtype=np.float64), meta=dict(evo_traj.meta))
    out.name = evo_traj.name
    return out


def with_evo_poses(evo_traj: Any) -> Any:
    """``evo_traj`` (positions and quaternions, as :func:`to_evo` and evo's association give it)
    with its SE(3) poses filled in by :func:`evo_poses_se3`: the matrices evo derives pose by pose
    the first time an alignment or a metric asks for them, in whole-array steps."""
    p = np.array(evo_traj.positions_xyz, dtype=np.float64)
    q = np.array(evo_traj.orientations_quat_wxyz, dtype=np.float64)
    return _evo_like(evo_traj, p, q, evo_poses_se3(q, p))


def evo_copy(evo_traj: Any) -> Any:
    """An independent copy of an evo trajectory whose poses are filled in (:func:`with_evo_poses`),
    for an evo call that changes its inputs (APE aligns the estimate in place): the same arrays as
    ``copy.deepcopy``, each representation copied whole instead of pose by pose."""
    return _evo_like(evo_traj, np.array(evo_traj.positions_xyz, dtype=np.float64),
                     np.array(evo_traj.orientations_quat_wxyz, dtype=np.float64),
                     np.array(evo_traj.poses_se3, dtype=np.float64))


def from_evo(evo_traj: Any, name: str | None = None) -> Trajectory:
    """Convert an evo ``PoseTrajectory3D`` back (quaternion reordered wxyz -> xyzw here)."""
    return Trajectory(
        np.array(evo_traj.timestamps, dtype=np.float64),
        np.array(evo_traj.positions_xyz, dtype=np.float64),
        np.roll(np.array(evo_traj.orientations_quat_wxyz, dtype=np.float64), -1, axis=1),
        name or getattr(evo_traj, "name", "") or "trajectory",
    )


def write_tum(path: str | Path, traj: Trajectory) -> Path:
    """Write ``timestamp tx ty tz qx qy qz qw`` rows, full float precision (evo reads it)."""
    path = Path(path)
    rows = np.column_stack([traj.t_s, traj.p_xyz_m, traj.quat_xyzw])
    np.savetxt(path, rows, delimiter=" ", fmt="%.9f")
    return path


def read_tum(path: str | Path, name: str | None = None) -> Trajectory:
    """Read a TUM trajectory file (``#`` comments allowed)."""
    path = Path(path)
    try:
        rows = np.loadtxt(path, comments="#", ndmin=2)
    except (OSError, ValueError) as err:
        raise EstimationError(f"cannot read TUM file {path}: {err}") from err
    if rows.shape[1] != 8:
        raise EstimationError(
            f"TUM file {path} has {rows.shape[1]} columns per row, expected 8 "
            "(timestamp tx ty tz qx qy qz qw)"
        )
    return Trajectory(rows[:, 0], rows[:, 1:4], rows[:, 4:8], name or path.stem)
