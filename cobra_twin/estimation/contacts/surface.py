"""The sand surface under the body, per sample, from the trial's own forces and gaps.

On deformable ground a link carries load from the moment it meets the sand SURFACE, and
the load grows as it sinks (the twin's sand, ``cobra_twin.sim.sand``: a compliant support
from z = 0, the RFT flat-plate stiffness per link). The kinematic gap (``isolate``) is a
link's height above the plane fitted under the body, that is above the deepest links: so
the surface lies at a height ``S(t)`` above that plane, the sinkage of the deepest links,
and it moves with time: when the gait lifts links the weight is shared by fewer and each
sinks further. A fixed gap threshold (or one fraction of a per-trial stance depth, see
``depth``) misses that: it is the same for a stance on twelve links and on seven.

A second per-trial height, for comparison: :func:`event_gap` is the median gap at which the
estimated normal force crosses the stance threshold (its onsets and lift-offs), where links
take and shed load.

The level ``S(t)`` follows from a linear support, a link's normal force ``k (S - g)`` while
its gap ``g`` is below the surface: the weight ``W`` is carried by the links under it,

    sum_i max(0, S(t) - g_i(t)) = W / k,                                        (1)

which, for a given compliance ``1/k``, fixes ``S(t)`` per sample (water filling:
:func:`water_level`). The stiffness ``k`` (N/m per link) is one number of the trial, fitted
from the trial's own force estimate: the ``k`` whose predicted forces ``k max(0, S - g)``
match the estimated normal forces best in the least-squares sense over the gait's samples
(:func:`fit_compliance`; a log-spaced search between a physical floor and ceiling, see
:data:`MIN_SINKAGE_M`). No value is chosen per ground or per robot: a softer sand gives
a lower ``k``, a larger ``W / k`` and a higher surface.

How the level serves contact: with the gaps in units of ``S(t)`` (``gap_m / level_m``), the
gap fusion's fixed mid-point becomes a fraction of the surface level at each sample. On the
stand-in family this does NOT hold up as the detector's default (issue 12, measured by
``benchmarks/sand_surface_study.py``, ``score_surface``): the fitted ``k`` does not follow the
sand's stiffness where the sinkages are small against the kinematic gap's error behind the
gear play (firm sand: the least-squares ``k`` is pulled soft, errors-in-variables
attenuation), and the fusion, whose mid-point fraction is chosen on other trials, then counts
too much or too little stance. Under leave-one-out over the five sand members (constants
chosen per fold on the other four) the mean held-out objective is 1.63 with the surface level,
1.69 with the event gap, 1.79 with the three lengths offered together, against 2.01 with the
stance depth; each length's best candidate on a member's own truth reaches 2.44-2.45, as a
fixed mid-point does (2.42): a per-trial length adds no reach, and none carries across members.
The detector keeps its per-trial stance depth (``depth``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.events import remove_short

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the stiffnesses searched, as the summed sinkage ``W / k`` they give (m): from 1 mm (the
#: stiffest sand the kinematics could tell from rigid ground: a sinkage under the gap's own
#: error) to every link sunk by the shell's diameter (``n_links * 2 * radius``, set per call)
MIN_SINKAGE_M = 0.001
N_STIFFNESSES = 80


@dataclass(frozen=True)
class SurfaceLevel:
    """A trial's support stiffness and the surface height above the plane under the body.

    Attributes
    ----------
    stiffness_n_per_m : fitted per-link support stiffness ``k`` (N/m); NaN when the best fit
        lies at either end of the search (not identified).
    level_m : (N,) surface height ``S(t)`` above the plane under the body (m), from (1) with
        that ``k``; NaN everywhere when ``k`` is not identified.
    rms_n : RMS misfit (N) of the predicted per-link forces at the best ``k``.
    """

    stiffness_n_per_m: float
    level_m: FloatArray
    rms_n: float

    @property
    def identified(self) -> bool:
        return bool(np.isfinite(self.stiffness_n_per_m))


def water_level(gap_m: FloatArray, volume_m: float | FloatArray) -> FloatArray:
    """The level ``S`` (N,) with ``sum_i max(0, S - gap_i) = volume`` per row of ``gap_m`` (N, L).

    ``volume_m`` (m, scalar or (N,)): the summed sinkage ``W / k``; must be positive. The
    level lies between the ``m``-th and ``(m+1)``-th lowest gap for exactly one ``m``.
    """
    return _SortedGaps(gap_m).level(volume_m)


class _SortedGaps:
    """Gaps (N, L) sorted per sample once, for the levels of many volumes."""

    def __init__(self, gap_m: FloatArray) -> None:
        self.sorted = np.sort(gap_m, axis=1)
        self.cumsum = np.cumsum(self.sorted, axis=1)
        self.count = np.arange(1, gap_m.shape[1] + 1)
        self.above = np.concatenate([self.sorted[:, 1:], np.full((len(gap_m), 1), np.inf)], axis=1)

    def level(self, volume_m: float | FloatArray) -> FloatArray:
        vol = np.broadcast_to(np.asarray(volume_m, float), (self.sorted.shape[0],))
        if not np.all(vol > 0):
            raise ContactError(f"water level needs a positive volume; got min {float(vol.min())} m")
        level = (vol[:, None] + self.cumsum) / self.count  # the level if the m lowest links are under it
        # the first m whose level stays below the next link is the answer (the levels of
        # smaller m lie above their next link, and that makes this one lie above its own)
        out: FloatArray = level[np.arange(len(level)), np.argmax(level <= self.above, axis=1)]
        return out


def predicted_forces(gap_m: FloatArray, stiffness_n_per_m: float, weight_n: float) -> tuple[FloatArray, FloatArray]:
    """Per-link normal forces (N, L) of the linear support with stiffness ``k`` carrying
    ``weight_n``, and the surface level (N,) (m) they imply (see module doc, (1))."""
    level = water_level(gap_m, weight_n / stiffness_n_per_m)
    return stiffness_n_per_m * np.maximum(level[:, None] - gap_m, 0.0), level


def fit_compliance(fn_n: FloatArray, gap_m: FloatArray, weight_n: float, max_sinkage_m: float,
                   use: BoolArray | None = None) -> SurfaceLevel:
    """The trial's support stiffness and surface level (see module doc).

    Parameters
    ----------
    fn_n : (N, L) estimated normal forces, N.
    gap_m : (N, L) kinematic gaps, m.
    weight_n : the robot's weight, N.
    max_sinkage_m : the summed sinkage ``W / k`` of the softest support searched (m; every
        link sunk by the body's height).
    use : (N,) samples the stiffness is fitted on (the gait after the still start); all
        where None or empty. The level is returned for every sample.
    """
    if not (weight_n > 0 and max_sinkage_m > MIN_SINKAGE_M):
        raise ContactError(f"compliance fit needs a positive weight ({weight_n} N) and a largest sinkage above "
                           f"{MIN_SINKAGE_M} m ({max_sinkage_m} m)")
    sel = use if use is not None and use.any() else np.ones(len(gap_m), bool)
    f, g = fn_n[sel], gap_m[sel]
    stiff = weight_n / np.geomspace(max_sinkage_m, MIN_SINKAGE_M, N_STIFFNESSES)  # softest first
    gaps = _SortedGaps(g)
    rms = np.array([float(np.sqrt(np.mean((f - k * np.maximum(gaps.level(weight_n / k)[:, None] - g, 0.0)) ** 2)))
                    for k in stiff])
    best = int(np.argmin(rms))
    if best in (0, N_STIFFNESSES - 1):
        return SurfaceLevel(float("nan"), np.full(len(gap_m), np.nan), float(rms[best]))
    k = float(stiff[best])
    return SurfaceLevel(k, water_level(gap_m, weight_n / k), float(rms[best]))


def event_gap(fn_n: FloatArray, gap_m: FloatArray, t_s: FloatArray, threshold_n: float, min_dwell_s: float,
              use: BoolArray | None = None) -> float:
    """Median gap (m) of the links at the stance events of the estimated force: the samples
    where ``fn_n`` (N, L) crosses ``threshold_n`` (N) up or down, after phases shorter than
    ``min_dwell_s`` (s) are removed (``events.remove_short``), over the samples ``use`` (N,)
    (all where None); NaN without an event."""
    loaded = remove_short(fn_n > threshold_n, t_s, min_dwell_s)
    rows, cols = np.nonzero(np.diff(loaded.astype(np.int8), axis=0))
    rows = rows + 1
    if use is not None:
        keep = use[rows]
        rows, cols = rows[keep], cols[keep]
    return float(np.median(gap_m[rows, cols])) if rows.size else float("nan")
