"""How far the estimated stance onsets sit from the true ones (reads contact truth: scoring only).

Issue 12 scores onsets matched one to one within 5 % of the gait period; a miss says nothing
of whether the estimate is late by a constant a correction could take out (a filter's lag, the
play's take-up time, sand sinkage) or scattered. :func:`onset_offsets` matches the onsets of
each link within a WIDE window (half a period by default) and gives the signed offsets
(estimate minus truth): their median and quartiles, the share within the tolerance as they are
and with the trial's median taken out (what the best constant shift could reach, an upper
bound: the shift is read from the truth), and per link the median offset and the spread about
it (the median absolute deviation): a link whose offset repeats cycle after cycle (small
spread) and differs from the others' is biased by something of that link (its place on the
body, its joints' play), not by noise.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.estimation.contacts.score import ContactTruth, match_onsets
from cobra_twin.estimation.contacts.score_stance import (
    TOLERANCE_PERIOD_FRACTIONS,
    StanceRule,
    clean_phases,
    edges,
    true_stance,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: the matching window of :func:`onset_offsets`, as a fraction of the gait period
WIDE_WINDOW_PERIODS = 0.5


@dataclass(frozen=True)
class OnsetOffsets:
    """Signed onset offsets (estimate minus truth, s) of one trial (see module doc).

    ``n_matched`` of ``n_true`` true onsets matched within ``window_s``; ``median_s``,
    ``p25_s``, ``p75_s`` of their offsets; ``within_tol`` the share within ``tol_s``,
    ``within_tol_shifted`` the same with ``median_s`` taken out; per link (L,) the median
    offset ``link_median_s`` and the median absolute deviation about it ``link_spread_s``
    (NaN where a link has no matched onset).
    """

    n_true: int
    n_matched: int
    window_s: float
    tol_s: float
    median_s: float
    p25_s: float
    p75_s: float
    within_tol: float
    within_tol_shifted: float
    link_median_s: tuple[float, ...]
    link_spread_s: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def onset_offsets(est: BoolArray, true: BoolArray, t_s: FloatArray, period_s: float,
                  window_periods: float = WIDE_WINDOW_PERIODS,
                  tol_periods: float = TOLERANCE_PERIOD_FRACTIONS[0]) -> OnsetOffsets:
    """Offsets of an estimated stance (N, L) against a true one (N, L) at ``t_s``, both
    already cleaned (``score_stance.clean_phases``), matched within ``window_periods`` of the
    period ``period_s``; the tolerance ``tol_periods`` of it."""
    window, tol = window_periods * period_s, tol_periods * period_s
    on_t, on_e = edges(true, t_s, True), edges(est, t_s, True)
    per_link = [np.array([e - t for t, e in match_onsets(a, b, window)]) for a, b in zip(on_t, on_e, strict=True)]
    every = np.concatenate(per_link) if per_link else np.zeros(0)
    nan = float("nan")
    med = float(np.median(every)) if every.size else nan
    q25, q75 = (float(np.percentile(every, q)) for q in (25, 75)) if every.size else (nan, nan)
    return OnsetOffsets(
        sum(len(a) for a in on_t), int(every.size), window, tol, med, q25, q75,
        float(np.mean(np.abs(every) <= tol)) if every.size else nan,
        float(np.mean(np.abs(every - med) <= tol)) if every.size else nan,
        tuple(float(np.median(o)) if o.size else nan for o in per_link),
        tuple(float(np.median(np.abs(o - np.median(o)))) if o.size else nan for o in per_link))


def diagnose_offsets(est_state: BoolArray, t_s: FloatArray, truth: ContactTruth, total_mass_kg: float,
                     period_s: float, *, t_from_s: float = 0.0, weight_fraction: float = 0.02) -> OnsetOffsets:
    """:func:`onset_offsets` of an estimate (N, L) at ``t_s`` against the truth's stance at
    ``weight_fraction`` of the weight, both cleaned by the stance rule, from ``t_from_s``."""
    rule = StanceRule(weight_fraction=weight_fraction)
    sel = t_s >= t_from_s
    est = clean_phases(est_state, t_s, rule)[sel]
    true = true_stance(truth, t_s, total_mass_kg * GRAVITY_MPS2, rule)[sel]
    return onset_offsets(est, true, t_s[sel], period_s)


def offsets_line(o: OnsetOffsets) -> str:
    """One line of the benchmark's stderr: the offsets in ms."""
    def ms(x: float) -> str:
        return f"{1000 * x:+.0f}" if np.isfinite(x) else "nan"

    spread = [s for s in o.link_spread_s if np.isfinite(s)]
    return (f"{'':20s} onset offsets (est - true, matched within {1000 * o.window_s:.0f} ms) {o.n_matched}/{o.n_true}: "
            f"median {ms(o.median_s)} ms, quartiles {ms(o.p25_s)} / {ms(o.p75_s)} ms, within {1000 * o.tol_s:.0f} ms "
            f"{o.within_tol:.2f} (median taken out {o.within_tol_shifted:.2f}) | per link "
            f"{' '.join(ms(x) for x in o.link_median_s)} ms, spread about them (MAD) median "
            f"{1000 * float(np.median(spread)) if spread else float('nan'):.0f} ms")
