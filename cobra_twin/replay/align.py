"""Twin against hardware, aligned in time, in space and cycle by cycle.

- **Time**: the twin is driven by the log's own command stamps from the hardware run's first
  sample (``drive``), so the two runs share the log's clock by construction. What is left is
  the residual lag of the joints' response (servo bus delay, goal filter, play): the lag that
  maximises the cross-correlation of the joint angles over the steady cycles
  (:func:`residual_lag_s`, parabolic sub-sample refinement; positive: the hardware lags).
- **Space**: the twin starts on the trial's start pose (``drive``); for the path comparison
  the twin's head path is also put on the hardware's by evo's SE(3) Umeyama alignment
  (:func:`path_comparison`, APE with and without it).
- **Cycles**: both runs are cut by the hardware run's segmentation of its commands (the same
  commanded gait phase; the twin's commands are the same goals), so cycle k of the twin is
  cycle k of the hardware (:func:`on_samples` puts a twin signal on the hardware's stamps).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ReplayError
from cobra_twin.estimation.evaluate import evaluate
from cobra_twin.estimation.trajectory import Trajectory
from cobra_twin.locomotion import Run, Segmentation, interp_columns

F64 = NDArray[np.float64]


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

    The cross-correlation of the mean-removed joint angles (summed over joints) on a uniform
    grid at the hardware's median step, maximised over +-``max_lag_s`` with a parabolic
    refinement around the best step.

    Raises
    ------
    ReplayError if the steady cycles hold too few samples for the lag window.
    """
    t = hw.t_s[steady_mask(hw, seg)]
    if t.size < 10:
        raise ReplayError(f"run {hw.name}: {t.size} samples in the steady cycles; too few to align in time")
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1], dt)
    n_lag = int(round(max_lag_s / dt))
    if grid.size <= 4 * n_lag:
        raise ReplayError(f"run {hw.name}: steady span {grid[-1] - grid[0]:.2f} s is too short for a lag "
                          f"search of +-{max_lag_s} s")
    a = interp_columns(grid, hw.t_s, hw.q_rad)
    b = interp_columns(grid, twin.t_s, twin.q_rad)
    a -= a.mean(axis=0)
    b -= b.mean(axis=0)
    core = slice(n_lag, grid.size - n_lag)
    lags = np.arange(-n_lag, n_lag + 1)
    score = np.array([float(np.sum(a[core] * b[core.start - k:core.stop - k])) for k in lags])
    i = int(np.argmax(score))
    frac = 0.0
    if 0 < i < lags.size - 1:
        y0, y1, y2 = score[i - 1], score[i], score[i + 1]
        den = y0 - 2.0 * y1 + y2
        frac = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    return float((lags[i] + frac) * dt)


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


def path_comparison(hw: Run, twin: Run, seg: Segmentation) -> PathComparison:
    """The twin's head path against the hardware's (see :class:`PathComparison`)."""
    ref = _head_track(hw, steady_mask(hw, seg), f"{hw.name}:head")
    est = _head_track(twin, steady_mask(twin, seg), f"{twin.name}:head")
    raw = evaluate(est, ref, max_diff_s=0.006, align="none")
    se3 = evaluate(est, ref, max_diff_s=0.006, align="se3")
    t_end = np.array([hw.t_ns[steady_mask(hw, seg)][-1]])
    d = on_samples(t_end, twin, twin.head_p_m)[0, :2] - on_samples(t_end, hw, hw.head_p_m)[0, :2]
    return PathComparison(raw.ape_rmse_m, se3.ape_rmse_m, float(np.hypot(d[0], d[1])), raw.path_length_ref_m)
