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

What it found (``benchmarks/contact_accuracy.py --leave-out`` at main f3748c5, each member with
its fold's constants; 2 % of the weight, gait 0.3 Hz: tolerance 167 ms, window 1.67 s). Median
offset / quartiles / share within 167 ms (with the median taken out) / per link, the spread
about the link's own median (MAD): ``rigid_nominal`` +90 / +32..+180 ms / 0.60 (0.73) / 10 ms;
``rigid_soft_light`` +100 / +30..+200 / 0.48 (0.77) / 25; ``rigid_stiff_round`` -30 / -125..0 /
0.77 (0.80) / 8; ``rigid_heavy_play_g2`` -30 / -160..+20 / 0.69 (0.69) / 10; ``rigid_g2_mu08`` 0 /
-40..+70 / 0.84 (0.84) / 3; ``ripples`` +5 / -83..+115 / 0.75 (0.75) / 63; ``sand_nominal`` +15 /
-120..+110 / 0.66 (0.72) / 7; ``sand_soft_round`` +245 / +140..+528 / 0.29 (0.61) / 12;
``sand_firm_light`` -50 / -108..+110 / 0.70 (0.63) / 10; ``sand_g2_play`` +40 / 0..+90 / 0.87
(0.94) / 8; ``sand_heavy`` +65 / +40..+150 / 0.80 (0.93) / 0. The medians differ in sign within
each kind of ground, so no lag per ground (nor the momentum observer's own, 1/K = 17 ms at
K = 60/s; the motion and force filters are zero-phase) takes them out: the whole estimate
moved 20 ms earlier changes onset F1 by -0.09..+0.06 per member (up on 7, down on 4); the
onsets alone moved (the stances lengthened, which also merges short estimated swings) by
-0.03..+0.10. The offsets are a bias per
link: they repeat cycle after cycle (spread 0-25 ms, 63 on the ripples) while the links'
medians differ by a standard deviation of 65-300 ms within a member (``rigid_nominal``: -240 to
+440 ms). With the true link angles (``--joint-truth``) onset F1 rises on the members with play
(``rigid_nominal`` 0.52 -> 0.78, ``rigid_soft_light`` 0.45 -> 0.87, ``rigid_heavy_play_g2``
0.59 -> 0.72, ``sand_nominal`` 0.59 -> 0.81) and not on ``rigid_stiff_round`` (no play, 0.59 ->
0.58): the play behind the encoders is the largest cause (see ``play_gap``); on soft sand
(``sand_soft_round``) the estimated force stays near zero for 0.3-0.6 s after the true force has
passed 2 % of the weight (the true force ramps: 10 % of the weight 290 ms after its onset).
Measured on the same held-out estimates and not kept (each moved onset F1 by less than +-0.1,
up on some members and down on others): the onset moved to the nearest sustained crossing of
the force evidence (or of the summed evidence) within 50-500 ms, or back along the force's run
above its mid-point; the gap's evidence against contact capped at 0.5-2; a decoder with the
stance rule's minimum durations (stance 100 ms, swing 30 ms) at switch costs 1-5 (0.59 -> 0.74
on ``rigid_stiff_round``, whose true stances chatter; lower on 8 of the 11); on sand the force
fit's gap prior widened to the trial's stance depth (``sand_nominal`` 0.69 -> 0.40).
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
