"""The per-link gap-bias diagnosis on constructed gaps and forces with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.estimation.contacts.detect import ResidualDetector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.estimation.contacts.score_link_bias import (
    at_onsets,
    crossing_gap,
    early_stance,
    loaded_gap,
    tracking,
    with_gap_offset,
)
from cobra_twin.model.spec import COBRA

T = np.arange(0.0, 12.0, 0.01)
PERIOD = 3.0
OFFSET = np.array([0.0, 0.02, -0.005])  # m, per link
WEIGHT = 100.0  # N


def _periodic_gap() -> tuple[np.ndarray, list[np.ndarray]]:
    """A gait of three links: each link's gap is 3 cm (1 - cos) over the period, plus its own
    offset, its onsets where the cosine term is 0 (at 3, 6 and 9 s)."""
    base = 0.03 * (1.0 - np.cos(2 * np.pi * T / PERIOD))
    gap = base[:, None] + OFFSET[None, :]
    return gap, [np.array([PERIOD, 2 * PERIOD, 3 * PERIOD]) for _ in OFFSET]


def test_the_gap_at_the_onsets_gives_each_links_offset_and_no_spread() -> None:
    gap, onsets = _periodic_gap()
    s = at_onsets(gap, T, onsets)
    assert s.median == pytest.approx(OFFSET, abs=1e-5)
    assert s.spread == pytest.approx(np.zeros(3), abs=1e-5)
    assert s.n.tolist() == [3, 3, 3]
    # a quarter period later the cosine term is 3 cm on every link
    assert at_onsets(gap, T, onsets, lag_s=PERIOD / 4).median == pytest.approx(OFFSET + 0.03, abs=1e-6)
    # a cycle whose gap differs shows as a spread; a link without onsets as NaN
    gap[np.searchsorted(T, 6.0), 1] += 0.01
    s = at_onsets(gap, T, [onsets[0], onsets[1], np.zeros(0)])
    assert s.median[1] == pytest.approx(OFFSET[1]) and s.spread[1] == pytest.approx(0.0)
    gap[np.searchsorted(T, 9.0), 1] += 0.01
    assert at_onsets(gap, T, onsets).median[1] == pytest.approx(OFFSET[1] + 0.01)
    assert np.isnan(s.median[2]) and s.n[2] == 0


def test_the_loaded_samples_give_each_links_gap_where_it_carries_load() -> None:
    """Each link carries 10 % of the weight where its gap is its offset (the cosine term 0 +-
    0.1 s); before ``from_s`` a loaded sample with a wrong gap is not read; an unloaded link NaN."""
    gap, onsets = _periodic_gap()
    fn = np.zeros_like(gap)
    near = np.abs(((T + 0.1) % PERIOD) - 0.1) <= 0.005
    fn[near, :2] = 10.0
    gap[:50, :2] = 0.5
    fn[:50, :2] = 10.0
    est = loaded_gap(gap, fn, WEIGHT, T, from_s=1.0)
    assert est[:2] == pytest.approx(OFFSET[:2], abs=1e-6)
    assert np.isnan(est[2])
    assert loaded_gap(gap, fn, WEIGHT, T, from_s=0.0)[0] > 0.1  # the wrong samples read


def test_the_force_up_crossings_read_the_gap_where_the_force_rises() -> None:
    gap = np.tile(np.linspace(0.0, 1.0, len(T))[:, None], (1, 2))
    fn = np.zeros_like(gap)
    fn[300:400, 0] = 5.0  # rises through 2 % of 100 N at sample 300, and 8 % never
    fn[700:800, 0] = 5.0
    i = np.array([300, 700])
    assert crossing_gap(gap, fn, WEIGHT, T, 0.0, 0.02)[0] == pytest.approx(np.median(gap[i, 0]))
    assert crossing_gap(gap, fn, WEIGHT, T, 5.0, 0.02)[0] == pytest.approx(gap[700, 0])
    assert np.isnan(crossing_gap(gap, fn, WEIGHT, T, 0.0, 0.08)[0]) and np.isnan(crossing_gap(gap, fn, WEIGHT, T,
                                                                                                 0.0, 0.02)[1])


def test_tracking_counts_no_common_level_and_leaves_out_missing_links() -> None:
    target = np.array([0.01, 0.03, 0.02, 0.05, np.nan])
    same = tracking(target + 0.004, target)  # a common level: tracked exactly
    assert same.r == pytest.approx(1.0) and same.residual_sd == pytest.approx(0.0, abs=1e-12)
    assert same.n_links == 4 and same.target_sd == pytest.approx(np.nanstd(target))
    flipped = tracking(-target, target)
    assert flipped.r == pytest.approx(-1.0) and flipped.residual_sd == pytest.approx(2 * np.nanstd(target))
    assert np.isnan(tracking(target[:2], target[:2]).r)  # too few links for a correlation


def test_early_stance_marks_the_first_samples_after_each_onset() -> None:
    m = early_stance(T, [np.array([1.0, 4.0]), np.zeros(0)], 0.155)
    assert m[:, 0].sum() == 32 and not m[:, 1].any()  # 16 samples of 10 ms after each
    assert m[np.searchsorted(T, 1.0), 0] and not m[np.searchsorted(T, 1.0) - 1, 0]


def test_a_gap_offset_of_zero_leaves_the_decision_bit_identical() -> None:
    """The detector decides from a fit with a zero offset exactly as from the fit itself, and a
    per-link offset is taken out of that link's gap alone."""
    n = 200
    z = np.zeros((n, 3))
    motion = MotionInput(np.arange(n) * 0.01, np.zeros((n, 11)), np.zeros((n, 11)), np.zeros((n, 11)),
                         np.tile(np.eye(3), (n, 1, 1)), z, z)
    det = ResidualDetector(ChainModel.from_spec(COBRA), ground="rigid")
    fit = det.fit(motion)
    L = fit.forces.gap_m.shape[1]
    assert np.array_equal(det.decide(with_gap_offset(fit, np.zeros(L))).state, det.decide(fit).state)
    off = np.zeros(L)
    off[3] = 0.01
    moved = with_gap_offset(fit, off).forces.gap_m
    assert np.array_equal(np.delete(moved, 3, axis=1), np.delete(fit.forces.gap_m, 3, axis=1))
    assert moved[:, 3] == pytest.approx(fit.forces.gap_m[:, 3] - 0.01)
