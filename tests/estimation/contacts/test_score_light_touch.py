"""The light-touch breakdown: classes of link-samples and the true link heights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts import score_family as sf
from cobra_twin.estimation.contacts import score_light_touch as lt


def test_breakdown_counts_and_describes_each_class() -> None:
    est = np.array([[True, False], [False, False], [True, True], [False, True]])
    truth = np.array([[True, True], [False, True], [False, True], [False, True]])
    true_fn = np.array([[10.0, 3.0], [0.0, 4.0], [0.0, 20.0], [0.0, 8.0]])
    fit_fn = np.array([[9.0, 0.1], [0.0, 0.2], [2.0, 18.0], [0.1, 7.0]])
    gap = np.array([[0.001, 0.03], [0.04, 0.032], [0.02, 0.0], [0.045, 0.002]])
    low = np.array([[-0.02, -0.005], [0.01, -0.004], [0.001, -0.03], [0.02, -0.02]])
    rows = np.array([True, True, True, False])  # the last sample is not scored
    b = lt.breakdown(est, truth, true_fn, fit_fn, gap, low, 100.0, rows)
    assert b.est_duty == pytest.approx(3 / 6) and b.true_duty == pytest.approx(4 / 6)
    assert {k: c.n for k, c in b.classes.items()} == {"missed stance": 2, "false stance": 1, "stance": 2, "swing": 1}
    missed = b.classes["missed stance"]
    assert missed.true_force_pct[1] == pytest.approx(3.5) and missed.fit_force_pct[1] == pytest.approx(0.15)
    assert missed.gap_mm[1] == pytest.approx(31.0) and missed.lowest_mm[1] == pytest.approx(-4.5)
    assert b.classes["false stance"].gap_mm == (20.0, 20.0, 20.0)
    assert len(lt.breakdown_lines(b)) == 1 + len(lt.CLASSES)
    assert lt.figures_json(b)["classes"]["swing"]["n"] == 1


def test_breakdown_refuses_mismatched_shapes_and_empty_rows() -> None:
    a = np.zeros((3, 2))
    s = np.zeros((3, 2), dtype=bool)
    with pytest.raises(ContactError, match="shapes"):
        lt.breakdown(s, s, a, a, a, np.zeros((3, 3)), 1.0, np.ones(3, dtype=bool))
    with pytest.raises(ContactError, match="no sample"):
        lt.breakdown(s, s, a, a, a, a, 1.0, np.zeros(3, dtype=bool))


def test_true_lowest_point_on_rigid_ground(rigid_trial: Path) -> None:
    """On the rigid floor (z = 0) the lowest link rests on it at every sample while the gait lifts others."""
    run = sf.read_member(sf.FamilyLog("fixture", "rigid", 0.4, 1.0, True, rigid_trial, {}))
    low = lt.true_lowest_m(run)
    assert low.shape == (run.motion.t_s.size, run.model.n_links)
    assert abs(float(np.median(low.min(axis=1)))) < 0.005
    assert float(np.percentile(low.max(axis=1), 90)) > 0.01


def test_short_swings_tell_held_down_from_merged() -> None:
    t = np.arange(40) * 0.05
    truth = np.ones((40, 3), dtype=bool)
    truth[10:14, :] = False  # a 0.2 s swing on every link
    truth[20:34, 2] = False  # a 0.7 s swing: too long to count
    est = truth.copy()
    est[10:14, 0] = True  # link 0: held down through it
    est[0:14, 1] = False  # link 1: in swing through the stance before it
    sw = lt.short_swings(est, truth, t, np.ones(40, dtype=bool))
    assert sw == lt.ShortSwings(3, 1, 1, (pytest.approx(0.2),))  # type: ignore[arg-type]
    late = np.zeros(40, dtype=bool)
    late[15:] = True  # swings must start in the scored rows
    assert lt.short_swings(est, truth, t, late).n == 0
