"""The contact constraint's scoring against the truth (``score_play_fit``)."""

from __future__ import annotations

import numpy as np

from cobra_twin.estimation.contacts.score_play_fit import AFTER_ONSET_S, before_onsets


def test_before_onsets_marks_the_approach_to_each_links_own_onsets() -> None:
    t = np.arange(0.0, 3.0, 0.01)
    sel = before_onsets(t, [np.array([1.0]), np.array([]), np.array([0.5, 2.0])], 0.3)
    assert sel.shape == (300, 3) and not sel[:, 1].any()
    on = t[sel[:, 0]]
    assert on.min() == np.float64(t[70]) and on.max() <= 1.0 + AFTER_ONSET_S + 1e-9
    assert sel[45:56, 2].all() and sel[170:206, 2].all() and not sel[100:150, 2].any()
