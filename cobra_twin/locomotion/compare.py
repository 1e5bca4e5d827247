"""Sand against rigid ground, per gait and frequency: loss of advance and ratio of cost of transport.

Trials are grouped by gait and frequency; within a group each terrain's figure is the mean
of its trials' means over cycles (every trial weighs the same, however many cycles it had).
The 95 % intervals come from a two-level bootstrap: trials are resampled with replacement
within each terrain, then cycles within each drawn trial, so both the spread between
repeated trials and the spread between cycles of one trial are in the interval. With one
trial per terrain the interval holds the cycle-to-cycle spread only, and says so
(``n_trials``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class TrialCycles:
    """The per-cycle figures of one trial that the comparison needs.

    ``advance_m``, ``elec_energy_j``, ``mech_energy_j``: (K,) per whole steady cycle (energies
    NaN where unknown); ``mass_kg`` the robot's mass.
    """

    trial_id: str
    gait: str
    terrain: str
    freq_hz: float
    advance_m: F64
    elec_energy_j: F64
    mech_energy_j: F64
    mass_kg: float
    degraded: bool = False


@dataclass(frozen=True)
class TerrainComparison:
    """One gait at one frequency on rigid ground and on sand, with 95 % bootstrap intervals.

    ``loss_fraction = 1 - sand / rigid`` advance per cycle; ``cot_ratio_* = sand / rigid``
    cost of transport (None where energies are unknown). ``degraded_trials``: the trials behind
    it whose figures rest on degraded input (the comparison carries their mark).
    """

    gait: str
    freq_hz: float
    rigid_advance_m: float
    sand_advance_m: float
    loss_fraction: float
    loss_ci: tuple[float, float]
    cot_ratio_elec: float | None
    cot_ratio_elec_ci: tuple[float, float] | None
    cot_ratio_mech: float | None
    cot_ratio_mech_ci: tuple[float, float] | None
    n_trials: dict[str, int]
    n_cycles: dict[str, int]
    degraded_trials: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, object]:
        return dict(self.__dict__)


def _freq_key(f: float) -> float:
    return round(f, 3)


def _stats(trials: Sequence[TrialCycles]) -> tuple[float, float, float]:
    """Mean of trial means: advance per cycle, elec CoT, mech CoT (energy over mass x distance)."""
    adv = [float(np.mean(t.advance_m)) for t in trials]
    ce = [float(np.sum(t.elec_energy_j) / (t.mass_kg * np.sum(t.advance_m))) for t in trials]
    cm = [float(np.sum(t.mech_energy_j) / (t.mass_kg * np.sum(t.advance_m))) for t in trials]
    return float(np.mean(adv)), float(np.mean(ce)), float(np.mean(cm))


def _resample(trials: Sequence[TrialCycles], rng: np.random.Generator) -> list[TrialCycles]:
    out = []
    for i in rng.integers(0, len(trials), len(trials)):
        t = trials[int(i)]
        k = rng.integers(0, t.advance_m.size, t.advance_m.size)
        out.append(TrialCycles(t.trial_id, t.gait, t.terrain, t.freq_hz, t.advance_m[k],
                               t.elec_energy_j[k], t.mech_energy_j[k], t.mass_kg, t.degraded))
    return out


def _ci(x: F64) -> tuple[float, float] | None:
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    lo, hi = np.percentile(x, [2.5, 97.5])
    return float(lo), float(hi)


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def compare_terrains(trials: Sequence[TrialCycles], *, n_boot: int = 2000,
                     seed: int = 0) -> list[TerrainComparison]:
    """Sand against rigid for every gait and frequency that has trials on both.

    Trials with no whole cycle are left out. ``seed`` makes the intervals repeatable.
    """
    groups: dict[tuple[str, float], dict[str, list[TrialCycles]]] = {}
    for t in trials:
        if t.advance_m.size and t.terrain in ("rigid", "sand"):
            groups.setdefault((t.gait, _freq_key(t.freq_hz)), {}).setdefault(t.terrain, []).append(t)
    rng = np.random.default_rng(seed)
    out = []
    for (gait, freq), by in sorted(groups.items()):
        if "rigid" not in by or "sand" not in by:
            continue
        r, s = _stats(by["rigid"]), _stats(by["sand"])
        boots = np.empty((n_boot, 3))
        for b in range(n_boot):
            rb, sb = _stats(_resample(by["rigid"], rng)), _stats(_resample(by["sand"], rng))
            boots[b] = (1.0 - sb[0] / rb[0], sb[1] / rb[1], sb[2] / rb[2])
        loss_ci = _ci(boots[:, 0])
        out.append(TerrainComparison(
            gait=gait, freq_hz=freq, rigid_advance_m=r[0], sand_advance_m=s[0],
            loss_fraction=1.0 - s[0] / r[0], loss_ci=loss_ci if loss_ci is not None else (math.nan, math.nan),
            cot_ratio_elec=_finite(s[1] / r[1]), cot_ratio_elec_ci=_ci(boots[:, 1]),
            cot_ratio_mech=_finite(s[2] / r[2]), cot_ratio_mech_ci=_ci(boots[:, 2]),
            n_trials={k: len(v) for k, v in by.items()},
            n_cycles={k: int(sum(t.advance_m.size for t in v)) for k, v in by.items()},
            degraded_trials=tuple(t.trial_id for v in by.values() for t in v if t.degraded)))
    return out
