"""Long time series drawn with a bounded number of points, extremes kept (min/max envelope).

A report's interactive plot of a whole trial drew every k-th sample: its size grew with the
trial until a cap, and a spike narrower than k samples could vanish between two kept ones.
Here a series longer than the cap is cut into bins of ``k`` consecutive samples and each bin
gives its smallest and its largest sample, in time order: the line then reaches every
extreme the full series reaches, at the page's resolution (a bin is narrower than a pixel
column), and its point count no longer depends on the trial's length. Only the figures are
thinned: the Parquet tables and the recording keep every sample, and the figure says it is
an envelope and of how many samples (:meth:`Envelope.note`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

#: Points per trace at most in an interactive plot: the page's plots are at most ~1000 px
#: wide, and one minimum and one maximum per pixel column (999 bins, plus the first and last
#: sample) draw what every sample would. A 120 s trial's twelve torque traces at 100 Hz were
#: 144 000 points before (4000 per trace after the old every-k-th cap); bounded here, so a
#: plot's JSON and the memory the page takes to build it are the same for any trial length.
MAX_TRACE_POINTS = 2000


class Envelope(NamedTuple):
    """How a series of ``n_samples`` is drawn: whole (``bin_size`` 1) or as the min and max of
    each bin of ``bin_size`` consecutive samples."""

    n_samples: int
    bin_size: int

    @property
    def decimated(self) -> bool:
        return self.bin_size > 1

    def note(self) -> str:
        """What the figure says of its points ("" when every sample is drawn)."""
        if not self.decimated:
            return ""
        return (f"each trace: min and max of every {self.bin_size} of its {self.n_samples} samples "
                f"(envelope for the page; the table keeps every sample)")


def envelope_for(n_samples: int, max_points: int = MAX_TRACE_POINTS) -> Envelope:
    """The binning that draws ``n_samples`` in at most ``max_points`` points (>= 4)."""
    if max_points < 4:
        raise ValueError(f"max_points {max_points} < 4: an envelope needs two bins of two points")
    if n_samples <= max_points:
        return Envelope(n_samples, 1)
    bins = (max_points - 2) // 2  # two points per bin, the first and the last sample beside them
    return Envelope(n_samples, -(-n_samples // bins))


def envelope_rows(y: F64, env: Envelope) -> NDArray[np.intp]:
    """Rows of ``y`` (N,) to draw: every row when ``env`` is not decimated; else per bin the
    row of its minimum and of its maximum (NaN ignored; an all-NaN bin gives its first row, a
    gap in the line), and the first and last rows, sorted and unique."""
    n = len(y)
    if n != env.n_samples:
        raise ValueError(f"series of {n} samples, envelope made for {env.n_samples}")
    if not env.decimated:
        return np.arange(n)
    k = env.bin_size
    bins = -(-n // k)
    pad = bins * k - n  # the last bin padded with values argmin/argmax never pick over a real one
    nan = np.isnan(y)
    lo = np.concatenate([np.where(nan, np.inf, y), np.full(pad, np.inf)]).reshape(bins, k)
    hi = np.concatenate([np.where(nan, -np.inf, y), np.full(pad, -np.inf)]).reshape(bins, k)
    start = np.arange(bins) * k
    rows = np.concatenate([start + lo.argmin(axis=1), start + hi.argmax(axis=1), [0, n - 1]])
    kept: NDArray[np.intp] = np.unique(np.minimum(rows, n - 1))
    return kept


def any_per_bin(state: NDArray[np.bool_], max_columns: int) -> NDArray[np.bool_]:
    """(M, L) rows of ``state`` (N, L) OR-ed over bins of ``ceil(N / max_columns)`` consecutive
    rows (``state`` itself when N <= ``max_columns``): a True sample is never lost."""
    n = state.shape[0]
    k = max(1, -(-n // max_columns))
    if k == 1:
        return state
    out: NDArray[np.bool_] = np.logical_or.reduceat(state, np.arange(0, n, k), axis=0)
    return out
