"""Stance depth of a deformable ground, per trial, from the trial's own dynamics and kinematics.

On sand a link carries load while it is sunk, and how far above the deepest link a link can
still be sunk depends on the sand (its stiffness, the robot's weight): on the family of
stand-ins the gap below which links are in stance runs from 1.5 cm (firm sand) to 6 cm
(soft sand), so no one gap threshold serves every sand. The depth is read from the trial:

1. the residual is explained by friction-cone forces with the kinematic-gap prior off
   (:class:`~cobra_twin.estimation.contacts.isolate.IsolationConfig` ``gap_scale_m=None``):
   which links carry load then comes from the joint torques and the head's motion alone;
2. a link is loaded where that force exceeds ``weight_fraction`` of the robot's weight
   (force-plate practice, the stance definition of :mod:`score_stance`);
3. the stance depth is the gap threshold at which "gap below it" agrees best (F1 over the
   links and samples of the gait, after the still start) with "loaded". A best agreement at
   the top of the search (the shell's diameter) is no depth: the agreement only grows as
   every link is counted down, and the depth is reported as not found (NaN); so is a best
   depth under which every link-sample lies.

The gap fusion (``events.GapFusion.depth_fraction``) then puts its mid-point at a fraction of
that depth, the fraction chosen on training trials, and keeps its fixed mid-point where no
depth was found. The prior-free fit runs on every :data:`STRIDE`-th sample (the depth is one
number per trial; a 0.2-0.4 Hz gait at 100 Hz keeps every stance phase at half the samples).

Other agreements (:data:`CRITERIA`, issue 12, ``benchmarks/sand_depth_study.py``): on
``sand_soft_round`` 64 % of the gait's link-samples are loaded in the prior-free fit and F1
keeps rising to the search's top, where it reaches 2 p / (1 + p) for a loaded fraction p by
counting every link down; criteria that penalise that (macro-F1 of both classes, balanced
accuracy, F1 over the decisive forces only, the gap quantile at the loaded fraction) do find a
depth there (1.6-4.3 cm), but none keeps the order the sands need: the best fixed mid-point on
each member's own truth (``score_surface.oracle``) runs from 1.5 cm (``sand_firm_light``) to
5-6 cm (``sand_soft_round``, ``sand_g2_play``), ``sand_firm_light``'s at 0.38 of
``sand_nominal``'s; F1's depths put it at 0.64, every other criterion at 0.95 or above. Under leave-one-out over the five sand members the mean held-out objective
is 2.01 with F1 against 1.73-1.98 for the others (the leave-out grid's depth fractions; 1.56-1.89
with fractions up to 3), and no criterion brings ``sand_soft_round``'s duty error under 0.13
(0.149 with F1). The detector keeps F1.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.dynamics import G_WORLD_MPS2, ChainModel
from cobra_twin.estimation.contacts.isolate import IsolationConfig, isolate
from cobra_twin.estimation.contacts.residual import Prepared, Residual

FloatArray = NDArray[np.float64]

#: depths tried (m), log-spaced from 2 mm to the shell's diameter (no link sinks deeper than
#: the body is tall)
N_DEPTHS = 80
MIN_DEPTH_M = 0.002
STRIDE = 2
#: how "gap below d" is scored against "loaded" (:func:`agreement_depth`): ``f1`` (the
#: detector's: F1 of the loaded class), and, for the study only (``score_depth``; none beats
#: ``f1`` held out, see module doc), ``macro-f1`` (the mean of both classes' F1: counting every
#: link down scores 0 on the unloaded class), ``balanced`` (balanced accuracy), ``decisive`` (F1
#: over the link-samples whose force is decisive only: loaded above 2.5 x the load threshold,
#: unloaded below half of it, i.e. 5 % and 1 % of the weight at the detector's 2 %, the
#: stance definitions force-plate practice reports) and ``quantile`` (no curve: the gap below
#: which as many link-samples lie as are loaded)
CRITERIA = ("f1", "macro-f1", "balanced", "decisive", "quantile")
#: the ``decisive`` criterion's loaded / unloaded forces, as multiples of the load threshold
DECISIVE_ABOVE, DECISIVE_BELOW = 2.5, 0.5


@dataclass(frozen=True)
class StanceDepth:
    """A trial's stance depth (m), the agreement it reached (F1 for the detector's criterion,
    see :data:`CRITERIA`), and the loaded fraction of link-samples (from the prior-free force fit)."""

    depth_m: float
    agreement_f1: float
    loaded_fraction: float


def _criterion_curve(loaded: NDArray[np.bool_], g: FloatArray, depths: FloatArray, criterion: str) -> FloatArray:
    """The agreement (see :data:`CRITERIA`) of "gap below d" with ``loaded`` for each depth d."""
    n = loaded.size
    n_loaded = int(loaded.sum())
    below = g.ravel()[None, :] < depths[:, None]  # (depths, link-samples)
    tp = (below & loaded.ravel()).sum(axis=1).astype(float)
    n_below = below.sum(axis=1).astype(float)
    fp, fn = n_below - tp, n_loaded - tp
    tn = n - n_loaded - fp
    f1: FloatArray = 2.0 * tp / np.maximum(2.0 * tp + fp + fn, 1.0)
    if criterion == "f1":
        return f1
    if criterion == "macro-f1":
        f1_unloaded: FloatArray = 2.0 * tn / np.maximum(2.0 * tn + fp + fn, 1.0)
        return 0.5 * (f1 + f1_unloaded)
    balanced: FloatArray = 0.5 * (tp / max(n_loaded, 1) + tn / max(n - n_loaded, 1))
    return balanced


def agreement_depth(fn_free_n: FloatArray, gap_m: FloatArray, loaded_n: float, max_depth_m: float,
                    use: NDArray[np.bool_], criterion: str = "f1") -> StanceDepth:
    """The gap threshold (see module doc, step 3) from prior-free forces ``fn_free_n`` (N, L),
    gaps ``gap_m`` (N, L), the load threshold ``loaded_n`` (N), over the samples ``use`` (N,),
    by the agreement ``criterion`` (one of :data:`CRITERIA`; ``f1`` is the detector's)."""
    if max_depth_m <= MIN_DEPTH_M:
        raise ContactError(f"stance depth search up to {max_depth_m} m; it must exceed {MIN_DEPTH_M} m")
    if criterion not in CRITERIA:
        raise ContactError(f"stance depth criterion {criterion!r}; choose one of {', '.join(CRITERIA)}")
    fn, g = fn_free_n[use], gap_m[use]
    if criterion == "decisive":
        decisive = (fn > DECISIVE_ABOVE * loaded_n) | (fn < DECISIVE_BELOW * loaded_n)
        fn, g = fn[decisive], g[decisive]  # (link-samples,)
    loaded = fn > loaded_n
    if loaded.size == 0 or not loaded.any():
        return StanceDepth(float("nan"), float("nan"), 0.0)
    depths = np.geomspace(MIN_DEPTH_M, max_depth_m, N_DEPTHS)
    if criterion == "quantile":  # as many link-samples counted down as are loaded
        q = float(np.quantile(g, loaded.mean()))
        k = min(int(np.searchsorted(depths, q)), N_DEPTHS - 1)
        score = _criterion_curve(loaded, g, depths[k:k + 1], "f1")[0]
        found = MIN_DEPTH_M <= q < max_depth_m and not bool((g <= q).all())
        return StanceDepth(q if found else float("nan"), float(score), float(loaded.mean()))
    curve = _criterion_curve(loaded, g, depths, "f1" if criterion == "decisive" else criterion)
    k = int(np.argmax(curve))
    # at the top of the search, or counting every link-sample down: not identified
    identified = k < N_DEPTHS - 1 and not bool((g < depths[k]).all())
    depth = float(depths[k]) if identified else float("nan")
    return StanceDepth(depth, float(curve[k]), float(loaded.mean()))


class FreeFit(NamedTuple):
    """What the depth search reads: prior-free normal forces (M, L) N and gaps (M, L) m on
    every :data:`STRIDE`-th sample, which of those samples lie in the gait (M,), the load
    threshold (N) and the search's top (m, the shell's diameter)."""

    fn_n: FloatArray
    gap_m: FloatArray
    use: NDArray[np.bool_]
    loaded_n: float
    max_depth_m: float

    def depth(self, criterion: str = "f1") -> StanceDepth:
        """The stance depth by ``criterion`` (see :func:`agreement_depth`)."""
        return agreement_depth(self.fn_n, self.gap_m, self.loaded_n, self.max_depth_m, self.use, criterion)


def free_fit(model: ChainModel, prep: Prepared, residual: Residual, config: IsolationConfig,
             gap_m: FloatArray, from_s: float, weight_fraction: float = 0.02) -> FreeFit:
    """The prior-free force fit the depth is read from (module doc, steps 1-2; parameters as
    :func:`stance_depth`)."""
    every = slice(None, None, STRIDE)
    free = isolate(model, prep.take(every), Residual(residual.t_s[every], residual.r[every], residual.method),
                   replace(config, gap_scale_m=None))
    weight = model.total_mass_kg * abs(float(G_WORLD_MPS2[2]))
    return FreeFit(free.fn_n, gap_m[every], residual.t_s[every] >= from_s, weight_fraction * weight,
                   2.0 * model.radius_m)


def stance_depth(model: ChainModel, prep: Prepared, residual: Residual, config: IsolationConfig,
                 gap_m: FloatArray, from_s: float, weight_fraction: float = 0.02) -> StanceDepth:
    """A trial's stance depth on deformable ground (see module doc).

    Parameters
    ----------
    gap_m : (N, L) kinematic gaps (as the fit with the prior computed them), m.
    from_s : the gait's start (end of the still start), s on the residual's clock: the
        samples before it (every link down) say nothing about the depth.
    """
    return free_fit(model, prep, residual, config, gap_m, from_s, weight_fraction).depth()
