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
"""

from __future__ import annotations

from dataclasses import dataclass, replace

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


@dataclass(frozen=True)
class StanceDepth:
    """A trial's stance depth (m), the agreement F1 it reached, and the loaded fraction of
    link-samples (from the prior-free force fit)."""

    depth_m: float
    agreement_f1: float
    loaded_fraction: float


def agreement_depth(fn_free_n: FloatArray, gap_m: FloatArray, loaded_n: float, max_depth_m: float,
                    use: NDArray[np.bool_]) -> StanceDepth:
    """The gap threshold (see module doc, step 3) from prior-free forces ``fn_free_n`` (N, L),
    gaps ``gap_m`` (N, L), the load threshold ``loaded_n`` (N), over the samples ``use`` (N,)."""
    if max_depth_m <= MIN_DEPTH_M:
        raise ContactError(f"stance depth search up to {max_depth_m} m; it must exceed {MIN_DEPTH_M} m")
    loaded = fn_free_n[use] > loaded_n
    g = gap_m[use]
    if loaded.size == 0 or not loaded.any():
        return StanceDepth(float("nan"), float("nan"), 0.0)
    depths = np.geomspace(MIN_DEPTH_M, max_depth_m, N_DEPTHS)
    n_loaded = loaded.sum()
    f1 = np.array([2.0 * (loaded & (g < d)).sum() / (n_loaded + (g < d).sum()) for d in depths])
    k = int(np.argmax(f1))
    # at the top of the search, or counting every link-sample down: not identified
    identified = k < N_DEPTHS - 1 and not bool((g < depths[k]).all())
    depth = float(depths[k]) if identified else float("nan")
    return StanceDepth(depth, float(f1[k]), float(loaded.mean()))


def stance_depth(model: ChainModel, prep: Prepared, residual: Residual, config: IsolationConfig,
                 gap_m: FloatArray, from_s: float, weight_fraction: float = 0.02) -> StanceDepth:
    """A trial's stance depth on deformable ground (see module doc).

    Parameters
    ----------
    gap_m : (N, L) kinematic gaps (as the fit with the prior computed them), m.
    from_s : the gait's start (end of the still start), s on the residual's clock: the
        samples before it (every link down) say nothing about the depth.
    """
    every = slice(None, None, STRIDE)
    free = isolate(model, prep.take(every), Residual(residual.t_s[every], residual.r[every], residual.method),
                   replace(config, gap_scale_m=None))
    weight = model.total_mass_kg * abs(float(G_WORLD_MPS2[2]))
    use = residual.t_s[every] >= from_s
    return agreement_depth(free.fn_n, gap_m[every], weight_fraction * weight, 2.0 * model.radius_m, use)
