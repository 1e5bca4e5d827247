"""Where an estimate is aided: dead reckoning found from the filter's accepted updates (issue 11)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from cobra_twin.estimation.aiding import aiding_notes, assess_aiding, find_unaided


def _updates(rows):
    return pd.DataFrame(rows, columns=["t_s", "kind", "nis", "dof", "accepted", "reason"])


def test_gaps_longer_than_the_bound_and_the_tail_are_dead_reckoning() -> None:
    t = np.arange(0.0, 10.0001, 0.01)
    spans = [(x, x) for x in np.linspace(1.0, 3.0, 21)] + [(x, x) for x in np.linspace(5.0, 6.0, 11)]
    np.testing.assert_allclose(find_unaided(t, spans, 0.5), [(0.0, 1.0), (3.0, 5.0), (6.0, 10.0)])
    assert find_unaided(t, spans, 5.0) == []  # nothing longer than the bound
    # a relative pose covers the interval it measures
    assert find_unaided(t, [(0.2, 9.9)], 0.5) == []


def test_poses_past_the_last_aiding_measurement_are_not_aided() -> None:
    t = np.arange(0.0, 10.0001, 0.01)
    steps = np.linspace(1.05, 4.0, 60)
    rows = [(x, "relative_pose", 1.0, 6, True, "") for x in steps]
    rows += [(5.0, "relative_pose", 99.0, 6, False, "gate"), (6.0, "orientation", 1.0, 3, True, "")]
    rel = {float(x): float(x) - 0.05 for x in steps}
    a = assess_aiding(t, _updates(rows), rel, 0.5)
    assert a.last_aiding_s == 4.0 and a.last_kind == "relative_pose"  # a gated VO step and an attitude do not aid
    assert not a.aided[t > 4.0 + 1e-9].any()
    assert a.aided[(t >= 1.0) & (t <= 4.0)].all()
    assert not a.aided[t < 1.0 - 1e-9].any()  # before the camera: the start's dead reckoning
    notes = aiding_notes(a, 10.0)
    assert any("dead reckoning from t=4.00 s to the end" in n and "(VO) was at t=4.00 s" in n for n in notes)


def test_no_aiding_at_all_says_so() -> None:
    t = np.arange(0.0, 1.0, 0.01)
    a = assess_aiding(t, _updates([(0.5, "orientation", 1.0, 3, True, "")]), {}, 0.5)
    assert not a.any_aided and a.last_aiding_s is None
    assert aiding_notes(a, 1.0) == ["no aiding measurement was accepted: every pose is IMU dead reckoning"]
