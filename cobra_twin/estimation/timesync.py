"""Clock offsets between two streams from the cross-correlation of a shared signal
(angular speed: it needs no alignment of frames, so gyro, VO and trajectories all give it)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import EstimationError

F64 = NDArray[np.float64]


def signal_offset(t_a: F64, x_a: F64, t_b: F64, x_b: F64, *, max_offset_s: float = 0.5,
                  rate_hz: float = 200.0) -> float:
    """``dt`` maximising the correlation of ``x_a(t)`` with ``x_b(t + dt)``, s.

    So a stream-a event at ``t`` is seen by stream b at ``t + dt`` (``t_b = t_a + dt``).
    Signals are (N,) or (N, k) (e.g. angular velocity vectors in one frame: the correlation
    is summed over components). Both are linearly resampled at ``rate_hz``; the peak is
    refined by a parabola.

    Raises
    ------
    EstimationError
        If the streams overlap by less than four search ranges or the signal is flat.
    """
    t_a, x_a, t_b, x_b = (np.asarray(v, dtype=np.float64) for v in (t_a, x_a, t_b, x_b))
    x_a = x_a.reshape(len(t_a), -1)
    x_b = x_b.reshape(len(t_b), -1)
    lo = max(t_a[0], t_b[0] - max_offset_s) + max_offset_s
    hi = min(t_a[-1], t_b[-1] + max_offset_s) - max_offset_s
    if hi - lo < 2 * max_offset_s or len(t_a) < 3 or len(t_b) < 3:
        raise EstimationError(
            f"cannot estimate a clock offset: streams [{t_a[0]:.3f}, {t_a[-1]:.3f}] s and "
            f"[{t_b[0]:.3f}, {t_b[-1]:.3f}] s overlap too little for a search of +-{max_offset_s} s"
        )
    step = 1.0 / rate_hz
    grid = np.arange(lo, hi, step)
    a_all = _interp(grid, t_a, x_a)
    ok_a = _covered(grid, t_a)
    n_lag = int(round(max_offset_s * rate_hz))
    lags = np.arange(-n_lag, n_lag + 1)
    scores = np.zeros(len(lags))
    for k, lag in enumerate(lags):
        ok = ok_a & _covered(grid + lag * step, t_b)  # never correlate across a gap
        if ok.sum() < 10:
            continue
        a = a_all[ok] - a_all[ok].mean(axis=0)
        b = _interp(grid[ok] + lag * step, t_b, x_b)
        b = b - b.mean(axis=0)
        den = np.linalg.norm(a) * np.linalg.norm(b)
        scores[k] = float(np.sum(a * b) / den) if den > 0 else 0.0
    if not np.any(scores > 0.1):
        raise EstimationError(
            "cannot estimate a clock offset: the shared signal (angular speed) is flat or "
            "uncorrelated; pass an explicit offset"
        )
    i = int(np.argmax(scores))
    frac = 0.0
    if 0 < i < len(scores) - 1:
        y0, y1, y2 = scores[i - 1], scores[i], scores[i + 1]
        den = y0 - 2 * y1 + y2
        frac = 0.5 * (y0 - y2) / den if den != 0 else 0.0
    return float((lags[i] + frac) * step)


def _covered(t: F64, stamps: F64) -> NDArray[np.bool_]:
    """True where ``t`` lies between two samples no further apart than 3 median periods."""
    dt = np.diff(stamps)
    limit = 3.0 * float(np.median(dt))
    i = np.clip(np.searchsorted(stamps, t), 1, len(stamps) - 1)
    result: NDArray[np.bool_] = (t >= stamps[0]) & (t <= stamps[-1]) & (dt[i - 1] <= limit)
    return result


def _interp(t: F64, stamps: F64, x: F64) -> F64:
    """Column-wise linear interpolation of (N, k) samples at ``t``."""
    return np.column_stack([np.interp(t, stamps, x[:, j]) for j in range(x.shape[1])])
