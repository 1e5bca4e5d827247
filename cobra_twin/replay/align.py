"""Twin against hardware, aligned in time, in space and cycle by cycle.

- **Time**: the twin is driven by the log's own command stamps from the hardware run's first
  sample (``drive``), so the two runs share the log's clock by construction. What is left is
  the residual lag of the joints' response (servo bus delay, goal filter, play): the lag that
  maximises the normalised cross-correlation of the joint angles over the steady cycles
  (:func:`residual_lag_s`, refined between samples; positive: the hardware lags).
- **Space**: the twin starts on the trial's start pose (``drive``); for the path comparison
  the twin's head path is also put on the hardware's by evo's SE(3) Umeyama alignment
  (:func:`path_comparison`, APE with and without it).
- **Cycles**: both runs are cut by the hardware run's segmentation of its commands (the same
  commanded gait phase; the twin's commands are the same goals), so cycle k of the twin is
  cycle k of the hardware (:func:`on_samples` puts a twin signal on the hardware's stamps).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from cobra_twin.errors import EstimationError, ReplayError
from cobra_twin.estimation.evaluate import path_length_m, path_step_m
from cobra_twin.estimation.trajectory import Trajectory, evo_poses_se3, to_evo
from cobra_twin.locomotion import Run, Segmentation, interp_columns

F64 = NDArray[np.float64]
_PATH_MAX_DIFF_S = 0.006  # head-pose pairing window, s (the runs' 200 Hz / 100 Hz samples)
#: Poses put through the SE(3) alignment at a time (:func:`aligned_positions`): their 4x4
#: matrices (128 B each, and evo's per-pose copies of them, some 0.25 kB each) are held for one
#: block only, not for the whole path (some 30 MB over a 300 s trial's 100 Hz head path).
ALIGN_BLOCK_POSES = 4096


def on_samples(t_ns: NDArray[np.int64], src: Run, values: F64) -> F64:
    """``values`` (M, K), sampled on ``src.t_ns``, linearly at ``t_ns`` (N,) -> (N, K)."""
    ref = int(src.t0_ns)
    return interp_columns((t_ns - ref).astype(np.float64), (src.t_ns - ref).astype(np.float64), values)


def steady_mask(run: Run, seg: Segmentation) -> NDArray[np.bool_]:
    """(N,) samples of ``run`` inside the segmentation's whole steady cycles."""
    b = seg.cycle_bounds_s
    t = run.t_s
    mask: NDArray[np.bool_] = (t >= b[0]) & (t <= b[-1])
    return mask


def residual_lag_s(hw: Run, twin: Run, seg: Segmentation, max_lag_s: float = 0.25) -> float:
    """Lag (s) of the hardware's joint angles behind the twin's over the steady cycles.

    The lag L that best superimposes the mean-removed joint angles, hardware q(t) on twin
    q(t - L), in least squares (the peak of their cross-correlation, normalised by the shifted
    signal's energy, which keeps the window's edges from biasing a plain correlation peak by up
    to half a sample): a coarse search over the hardware's steps within +-``max_lag_s``, then a
    bounded scalar refinement with the twin interpolated between its samples.

    Raises
    ------
    ReplayError if the steady cycles hold too few samples for the lag window.
    """
    mask = steady_mask(hw, seg)
    t = hw.t_s[mask]
    if t.size < 10:
        raise ReplayError(f"run {hw.name}: {t.size} samples in the steady cycles; too few to align in time")
    dt = float(np.median(np.diff(t)))
    if t[-1] - t[0] <= 4.0 * max_lag_s:
        raise ReplayError(f"run {hw.name}: steady span {t[-1] - t[0]:.2f} s is too short for a lag "
                          f"search of +-{max_lag_s} s")
    core = (t >= t[0] + max_lag_s) & (t <= t[-1] - max_lag_s)
    a = hw.q_rad[mask][core]
    a = a - a.mean(axis=0)
    t_core = t[core]

    def cost(lag: float) -> float:  # sum((a - (b - mean(b)))**2), its steps in place in b
        b = interp_columns(t_core - lag, twin.t_s, twin.q_rad)
        b -= b.mean(axis=0)
        np.subtract(a, b, out=b)
        return float(np.sum(np.square(b, out=b)))

    lags = np.arange(-max_lag_s, max_lag_s + 0.5 * dt, dt)
    k = int(np.argmin([cost(float(x)) for x in lags]))
    lo, hi = lags[max(k - 1, 0)], lags[min(k + 1, lags.size - 1)]
    res = minimize_scalar(cost, bounds=(float(lo), float(hi)), method="bounded", options={"xatol": 1e-5})
    return float(res.x)


class PathComparison(NamedTuple):
    """Head paths, twin against hardware, over the steady cycles (m).

    ``ape_rmse_m``: RMS head position error with the twin started on the trial's pose and no
    further alignment; ``ape_se3_rmse_m``: after evo's SE(3) alignment of the twin's path onto
    the hardware's; ``end_error_m``: horizontal distance between the two heads at the last
    cycle boundary; ``path_length_hw_m``: the hardware head's path over the same span.
    """

    ape_rmse_m: float
    ape_se3_rmse_m: float
    end_error_m: float
    path_length_hw_m: float


def _head_track(run: Run, mask: NDArray[np.bool_], name: str) -> Trajectory:
    return Trajectory(run.t_ns[mask].astype(np.float64) * 1e-9, run.head_p_m[mask], run.head_quat_xyzw[mask], name)


def _ape_rmse_m(ref_sync: Any, est_sync: Any) -> float:
    """evo's APE (translation part) RMSE, m, of two associated paths as they are (evo's
    translation APE reads their positions only: no SE(3) matrix is formed)."""
    from evo import main_ape
    from evo.core import metrics

    res = main_ape.ape(ref_sync, est_sync, metrics.PoseRelation.translation_part, align=False, correct_scale=False)
    return float(res.stats["rmse"])


def aligned_positions(ref_sync: Any, est_sync: Any, block: int = ALIGN_BLOCK_POSES) -> F64:
    """(N, 3) positions, m, of ``est_sync`` after evo's SE(3) Umeyama alignment onto ``ref_sync``:
    what ``est_sync.align(ref_sync)`` (``main_ape.ape(..., align=True)``) leaves in its
    ``positions_xyz``, bit for bit, with the SE(3) matrices formed ``block`` poses at a time.

    The alignment's steps are evo's: Umeyama's rotation and translation from the whole paths'
    positions, then each pose's matrix (evo's, :func:`~cobra_twin.estimation.trajectory.evo_poses_se3`)
    left-multiplied by the alignment by evo's own ``transform`` (one ``np.dot`` per pose), the
    position read from the product; each pose's product depends on that pose alone, so the
    blocks give what the whole path gives.
    """
    from evo.core import geometry, lie_algebra
    from evo.core.trajectory import PosePath3D

    p = np.asarray(est_sync.positions_xyz, dtype=np.float64)
    q = np.asarray(est_sync.orientations_quat_wxyz, dtype=np.float64)
    r_a, t_a, _ = geometry.umeyama_alignment(p.T, np.asarray(ref_sync.positions_xyz).T, False)
    transform = lie_algebra.se3(r_a, t_a)
    out = np.empty_like(p)
    for a in range(0, p.shape[0], block):
        b = min(a + block, p.shape[0])
        part = PosePath3D(positions_xyz=p[a:b], orientations_quat_wxyz=q[a:b],
                          poses_se3=list(evo_poses_se3(q[a:b], p[a:b])))
        part.transform(transform)
        out[a:b] = part.positions_xyz
    return out


def _associate(est: Trajectory, ref: Trajectory, name: str) -> tuple[Any, Any]:
    """evo's nearest-time association of the two head paths (``ref_sync``, ``est_sync``), their
    positions and quaternions only."""
    from evo.core import sync

    try:
        ref_sync, est_sync = sync.associate_trajectories(to_evo(ref), to_evo(est), max_diff=_PATH_MAX_DIFF_S,
                                                         offset_2=0.0)
    except sync.SyncException as err:
        raise ReplayError(f"run {name}: head paths do not pair up (association failed: {err})") from err
    return ref_sync, est_sync


def path_comparison(hw: Run, twin: Run, seg: Segmentation, *, block: int = ALIGN_BLOCK_POSES) -> PathComparison:
    """The twin's head path against the hardware's (see :class:`PathComparison`).

    The figures of ``estimation.evaluate.evaluate`` (``max_diff_s`` 6 ms, alignment none and
    se3), from one evo association and two APEs: the relative pose errors ``evaluate`` also
    computes (two evo RPE runs per call, most of its cost) are not part of the path gap. The
    aligned APE is evo's on the positions evo's alignment gives (:func:`aligned_positions`,
    ``block`` poses at a time), so no path's SE(3) matrices are held whole.

    Raises
    ------
    ReplayError if fewer than 3 head poses pair up within 6 ms.
    """
    from evo.core.trajectory import PoseTrajectory3D

    ref = _head_track(hw, steady_mask(hw, seg), f"{hw.name}:head")
    est = _head_track(twin, steady_mask(twin, seg), f"{twin.name}:head")
    ref_sync, est_sync = _associate(est, ref, twin.name)
    if ref_sync.num_poses < 3:
        raise ReplayError(f"run {twin.name}: only {ref_sync.num_poses} head poses pair up within "
                          f"{_PATH_MAX_DIFF_S} s of the hardware's; the runs do not overlap")
    t0, t1 = float(ref_sync.timestamps[0]), float(ref_sync.timestamps[-1])
    span = ref.p_xyz_m[(ref.t_s >= t0) & (ref.t_s <= t1)]
    length = path_length_m(span, path_step_m(span))
    del ref, est, span
    raw = _ape_rmse_m(ref_sync, est_sync)
    aligned = PoseTrajectory3D(positions_xyz=aligned_positions(ref_sync, est_sync, block),
                               orientations_quat_wxyz=est_sync.orientations_quat_wxyz,
                               timestamps=est_sync.timestamps)
    aligned.name = est_sync.name
    del est_sync
    se3 = _ape_rmse_m(ref_sync, aligned)
    t_end = np.array([hw.t_ns[steady_mask(hw, seg)][-1]])
    d = on_samples(t_end, twin, twin.head_p_m)[0, :2] - on_samples(t_end, hw, hw.head_p_m)[0, :2]
    return PathComparison(raw, se3, float(np.hypot(d[0], d[1])), length)
