"""Signed onset offsets against a truth with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.estimation.contacts.score_offsets import offsets_line, onset_offsets

T = np.arange(0.0, 20.0, 0.01)
PERIOD = 1.0 / 0.3


def _stance(onsets: list[float], length_s: float = 1.0) -> np.ndarray:
    col = np.zeros(len(T), bool)
    for a in onsets:
        col[(T >= a) & (T < a + length_s)] = True
    return col


def test_a_late_link_and_a_scattered_one() -> None:
    """Link 0 is late by 0.25 s every cycle (a bias: outside the 5 % tolerance of 167 ms, no
    spread, the median taken out would match it), link 1 within +-0.05 s of the truth; a
    fourth true onset of link 1 unmatched within half a period (1.67 s)."""
    starts = [2.0, 2.0 + PERIOD, 2.0 + 2 * PERIOD]
    true = np.stack([_stance(starts), _stance(starts + [15.0])], axis=1)
    est = np.stack([_stance([s + 0.25 for s in starts]), _stance([starts[0] - 0.05, starts[1] + 0.05, starts[2]])],
                   axis=1)
    o = onset_offsets(est, true, T, PERIOD)
    assert (o.n_true, o.n_matched) == (7, 6)
    assert o.link_median_s[0] == pytest.approx(0.25, abs=0.011) and o.link_spread_s[0] == pytest.approx(0.0, abs=0.011)
    assert o.link_median_s[1] == pytest.approx(0.0, abs=0.011) and o.link_spread_s[1] == pytest.approx(0.05, abs=0.011)
    assert o.within_tol == pytest.approx(0.5)  # link 1's three, not link 0's
    assert o.tol_s == pytest.approx(0.05 * PERIOD) and o.window_s == pytest.approx(0.5 * PERIOD)
    assert "onset offsets" in offsets_line(o)


def test_no_estimated_onsets_gives_nan_figures() -> None:
    true = _stance([2.0])[:, None]
    o = onset_offsets(np.zeros_like(true), true, T, PERIOD)
    assert o.n_matched == 0 and np.isnan(o.median_s) and np.isnan(o.link_median_s[0])
    assert "nan" in offsets_line(o)
