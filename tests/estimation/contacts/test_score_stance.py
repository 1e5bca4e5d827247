"""Stance as gait analysis counts it, on force traces with known episodes (closed form)."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.estimation.contacts.score import ContactTruth
from cobra_twin.estimation.contacts.score_stance import (
    StanceRule,
    definition_ceiling,
    edges,
    onset_misses,
    score_phases,
    score_stance,
    stance_from_force,
    still_start_liftoff,
)

T = np.round(np.arange(0.0, 6.0, 0.001), 6)  # 1 kHz truth clock
W = 100.0  # N


def _trace() -> np.ndarray:
    """One link: 10 N on [0.5, 1.5), a 20 ms gap, 10 N on [1.52, 2.5), a 50 ms blip at 3.0,
    then 10 N on [4.0, 5.0); 1.5 N (between 1 % and 2 % of W) on [5.2, 5.8)."""
    f = np.zeros_like(T)
    for a, b, v in ((0.5, 1.5, 10.0), (1.52, 2.5, 10.0), (3.0, 3.05, 10.0), (4.0, 5.0, 10.0), (5.2, 5.8, 1.5)):
        f[(T >= a - 1e-9) & (T < b - 1e-9)] = v
    return f[:, None]


def test_gaps_merged_short_episodes_dropped_threshold_relative_to_weight() -> None:
    s = stance_from_force(_trace(), T, W, StanceRule(0.02))
    assert edges(s, T, True)[0] == pytest.approx([0.5, 4.0])  # the 20 ms gap merged, the 50 ms blip dropped
    assert edges(s, T, False)[0] == pytest.approx([2.5, 5.0])  # 1.5 N is below 2 % of 100 N
    s1 = stance_from_force(_trace(), T, W, StanceRule(0.01))
    assert edges(s1, T, True)[0] == pytest.approx([0.5, 4.0, 5.2])  # ... and above 1 %


def test_a_40_ms_gap_is_a_swing_and_a_120_ms_episode_a_stance() -> None:
    f = np.zeros_like(T)
    f[(T >= 1.0) & (T < 2.0)] = 10.0
    f[(T >= 2.04) & (T < 3.0)] = 10.0
    f[(T >= 4.0) & (T < 4.12)] = 10.0
    s = stance_from_force(f[:, None], T, W, StanceRule())
    assert edges(s, T, True)[0] == pytest.approx([1.0, 2.04, 4.0])


def _phases(shift_s: float, t: np.ndarray) -> np.ndarray:
    """Two links, each with 1 s stances every 2 s from 0.5 s, shifted by ``shift_s``."""
    s = np.zeros((len(t), 2), bool)
    for k in range(2):
        for a in (0.5 + 0.3 * k, 2.5 + 0.3 * k, 4.5 + 0.3 * k):
            s[(t >= a + shift_s - 1e-9) & (t < a + shift_s + 1.0 - 1e-9), k] = True
    return s


def test_event_tolerances_in_ms_and_as_a_fraction_of_the_period() -> None:
    t = np.round(np.arange(0.0, 6.0, 0.01), 6)
    true = _phases(0.0, t)
    same = score_phases(true, true, t, 2.0, 0.02)
    assert same.state_f1 == 1.0 and same.onset_f1 == {"50ms": 1.0, "100ms": 1.0, "5pct": 1.0}
    late = score_phases(_phases(0.08, t), true, t, 2.0, 0.02)  # 80 ms late: outside 50 ms, inside 100 ms (5 % of 2 s)
    assert late.onset_f1 == {"50ms": 0.0, "100ms": 1.0, "5pct": 1.0}
    assert late.liftoff_f1["50ms"] == 0.0 and late.liftoff_f1["100ms"] == 1.0
    # 6 stances of 100 samples; 8 samples of each lost at the front and gained at the back
    assert late.state_f1 == pytest.approx(2 * 552 / (2 * 552 + 48 + 48))
    assert late.duty_error == pytest.approx(0.0, abs=1e-12)
    extra = _phases(0.0, t)
    extra[(t >= 3.7) & (t < 4.2), 0] = True  # one extra stance
    sc = score_phases(extra, true, t, 2.0, 0.02)
    assert sc.onset_f1["50ms"] == pytest.approx(2 * 6 / (2 * 6 + 1))
    assert sc.duty_error == pytest.approx(50 / (2 * 600))


def _truth_of(fn: np.ndarray) -> ContactTruth:
    return ContactTruth(T, fn > 0, fn)


def test_still_start_liftoff_errors() -> None:
    """Every link down through a 2 s still start; link k lifts at 2.3 + 0.1 k s."""
    fn = np.full((len(T), 3), 30.0)
    for k in range(3):
        fn[T >= 2.3 + 0.1 * k, k] = 0.0
    t = np.round(np.arange(0.0, 6.0, 0.01), 6)
    est = np.ones((len(t), 3), bool)
    for k, late in enumerate((0.05, -0.02, 0.3)):
        est[t >= 2.3 + 0.1 * k + late, k] = False
    mass = 3 * 30.0 / GRAVITY_MPS2
    lo = still_start_liftoff(est, t, _truth_of(fn), mass, 2.0)
    assert lo.error_s == pytest.approx((0.05, -0.02, 0.3), abs=1e-6)
    assert lo.first_error_s == pytest.approx(0.05, abs=1e-6)  # the body's first lift-off: link 0
    assert lo.within_target == pytest.approx(2 / 3)
    assert lo.down_fraction == 1.0


def test_score_stance_cleans_the_estimate_with_the_same_rule() -> None:
    fn = np.zeros((len(T), 1))
    fn[(T >= 1.0) & (T < 3.0)] = 20.0
    t = np.round(np.arange(0.0, 6.0, 0.01), 6)
    est = ((t >= 1.0) & (t < 3.0))[:, None].copy()
    est[(t >= 2.0) & (t < 2.02)] = False  # a 20 ms flicker: merged
    est[(t >= 4.0) & (t < 4.05)] = True  # a 50 ms blip: dropped
    out = score_stance(est, t, _truth_of(fn), 20.0 / GRAVITY_MPS2, 2.0)
    assert [s.weight_fraction for s in out] == [0.01, 0.02, 0.05]
    assert all(s.state_f1 == 1.0 and s.onset_f1["50ms"] == 1.0 for s in out)


def _episodes(t: np.ndarray, spans: list[tuple[float, float]]) -> np.ndarray:
    col = np.zeros(len(t), bool)
    for a, b in spans:
        col[(t >= a - 1e-9) & (t < b - 1e-9)] = True
    return col


def test_onset_misses_put_each_unmatched_onset_in_one_class() -> None:
    """Tolerance 0.1 s, period 4 s. Link 0: one onset 0.15 s late (timing), a
    0.3 s estimated gap inside a true stance (split); link 1: a true 0.3 s swing the estimate
    stays down through (merged), a true stance it never sees (missed), an estimated stance
    in true swing (spurious)."""
    t = np.round(np.arange(0.0, 12.0, 0.01), 6)
    true = np.stack([_episodes(t, [(1.0, 2.0), (4.0, 6.0)]),
                     _episodes(t, [(1.0, 2.0), (2.3, 3.0), (5.0, 5.5), (9.0, 10.0)])], axis=1)
    est = np.stack([_episodes(t, [(1.15, 2.0), (4.0, 4.8), (5.1, 6.0)]),
                    _episodes(t, [(1.0, 3.0), (7.0, 7.5), (9.0, 10.0)])], axis=1)
    m = onset_misses(est, true, t, 0.1, 4.0)
    assert (m.n_true, m.n_est) == (6, 6)
    assert (m.matched, m.timing, m.split, m.spurious_stance, m.other_est) == (3, 1, 1, 1, 0)
    assert (m.merged, m.missed, m.other_true) == (1, 1, 0)
    assert m.missed_durations_s == pytest.approx((0.49,))
    assert m.true_short_swings == 1 and m.short_swing_s == pytest.approx(0.4)  # link 1's 0.3 s swing
    # every true onset and every estimated one is counted once
    assert m.matched + m.timing + m.merged + m.missed + m.other_true == m.n_true
    assert m.matched + m.timing + m.split + m.spurious_stance + m.other_est == m.n_est


def test_definition_ceiling_says_how_far_the_threshold_moves_onsets() -> None:
    """A force ramping to 10 N over 0.4 s crosses 1 % of the 100 N weight 0.16 s before 5 %:
    within 5 % of a 4 s period (0.2 s), not within 50 ms; 1 % and 2 % 0.04 s apart."""
    fn = np.zeros((len(T), 1))
    for a in (1.0, 3.0):
        fn[:, 0] += np.clip((T - a) / 0.4, 0.0, 1.0) * 10.0 * (T < a + 1.0)
    c = definition_ceiling(_truth_of(fn), np.round(np.arange(0.0, 6.0, 0.01), 6), W / GRAVITY_MPS2, 4.0)
    assert c["5pct_5pct"] == 1.0 and c["5pct_50ms"] == 0.0
    assert c["2pct_50ms"] == 1.0
    assert c["short_swings_filled_5pct"] == 1.0  # no swing shorter than 0.4 s to fill


def test_definition_ceiling_with_the_short_swings_filled() -> None:
    """Stances [1, 2) and [2.2, 3) s with a 0.2 s swing between (under a tenth of a 4 s
    period), and [4, 5): filling the swing loses one of three onsets: F1 2 * 2 / (3 + 2)."""
    fn = np.zeros((len(T), 1))
    for a, b in ((1.0, 2.0), (2.2, 3.0), (4.0, 5.0)):
        fn[(T >= a) & (T < b), 0] = 10.0
    c = definition_ceiling(_truth_of(fn), np.round(np.arange(0.0, 6.0, 0.01), 6), W / GRAVITY_MPS2, 4.0)
    assert c["short_swings_filled_5pct"] == pytest.approx(0.8)
