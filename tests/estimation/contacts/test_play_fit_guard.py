"""The play fit's guard: back to the torque-sign angles where the loaded links lie off one plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import make_detector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.isolate import IsolationConfig
from cobra_twin.estimation.contacts.play_fit import PlaneMisfit, falls_back, fit_play, guard_statistic, plane_misfit
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.model.spec import COBRA


def _lying(q: np.ndarray) -> MotionInput:
    """A robot lying level (head attitude the identity), still, torques zero, joint angles ``q``."""
    n = len(q)
    z = np.zeros((n, 3))
    return MotionInput(np.arange(n) * 0.01, q, np.zeros_like(q), np.zeros_like(q), np.tile(np.eye(3), (n, 1, 1)), z, z)


def _bent(n: int, deg: float) -> np.ndarray:
    shaft = np.zeros((n, 11))
    shaft[:, 4] = math.radians(deg)  # pitch joint 4 turned: the tail lifted off the plane
    return shaft


def test_links_the_play_can_put_on_one_plane_keep_the_fit() -> None:
    """6 deg of play, the shaft 2.5 deg inside it: the fit lays every loaded link onto the
    plane (misfit 17 mm -> under 1 mm), far under one gap scatter: the guard keeps it."""
    model = ChainModel.from_spec(COBRA)
    shaft = _bent(40, 2.5)
    out = fit_play(model, _lying(shaft), shaft, np.ones((40, 12), bool), math.radians(6.0), IsolationConfig(), None,
                   0.005)
    assert out.misfit is not None and out.misfit.before_m > 0.01 and out.misfit.after_m < 1e-3
    stat = guard_statistic(out)
    assert stat is not None and stat < 0.2 and not falls_back(stat, 1.0) and not falls_back(stat, None)


def test_links_off_one_plane_the_play_cannot_explain_fall_back() -> None:
    """0.5 deg of play, the shaft bent 5 deg: the loaded links stay centimetres off one plane
    after the fit (as on a rippled ground): the statistic is several gap scatters, the guard falls back."""
    model = ChainModel.from_spec(COBRA)
    shaft = _bent(40, 5.0)
    out = fit_play(model, _lying(shaft), shaft, np.ones((40, 12), bool), math.radians(0.5), IsolationConfig(), None,
                   0.005)
    stat = guard_statistic(out)
    assert out.misfit is not None and out.misfit.after_m > 0.02 and stat is not None and stat > 4.0
    assert falls_back(stat, 1.0) and not falls_back(stat, 10.0) and not falls_back(stat, None)
    assert not falls_back(float("nan"), 1.0)  # no sample with three loaded links: nothing to refuse


def test_the_misfit_is_the_robust_rms_about_each_samples_plane() -> None:
    from cobra_twin.estimation.contacts.play_fit import _plane_residuals

    h = np.array([[0.0, 0.002, -0.002, 9.0], [0.0, 0.01, 0.0, 0.0]])
    loaded = np.array([[True, True, True, False], [True, True, False, False]])  # the second: two links only
    r = _plane_residuals(h, loaded)
    np.testing.assert_allclose(r, [0.0, 0.002, -0.002])
    m = plane_misfit([r], [r / 2])
    assert m.before_m == pytest.approx(1.4826 * 0.002) and m.after_m == pytest.approx(1.4826 * 0.001)
    assert m.n_samples == 3 and m.statistic("after", 0.001) == pytest.approx(1.4826)
    assert m.statistic("ratio", 0.001) == pytest.approx(0.5)
    assert np.isnan(plane_misfit([], []).after_m)
    with pytest.raises(ContactError, match="guard"):
        PlaneMisfit(0.0, 0.0, 0).statistic("nope", 0.005)


def test_the_detector_falls_back_to_its_first_pass_only_with_the_guard() -> None:
    model = ChainModel.from_spec(COBRA)
    motion = _lying(_bent(200, 5.0))
    play = math.radians(0.5)
    plain = make_detector("observer", model, backlash_rad=play, still_start=False)
    fitted = make_detector("observer", model, backlash_rad=play, still_start=False, play_fit_gap_m=0.005)
    guarded = make_detector("observer", model, backlash_rad=play, still_start=False, play_fit_gap_m=0.005,
                            play_fit_guard=1.0)
    first, again, back = plain.fit(motion), fitted.fit(motion), guarded.fit(motion)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(back.forces.fn_n, first.forces.fn_n)  # the first pass's fit
    assert not np.array_equal(again.forces.fn_n, first.forces.fn_n)  # the unguarded fit moved
    thr = guarded.decide(back).thresholds  # type: ignore[attr-defined]
    assert thr["play_fit_fell_back"] is True and thr["play_fit_misfit"] > 1.0 and thr["play_fit_guard"] == 1.0
    # no guard: the play fit's thresholds as before it, no guard's keys
    assert not any(k in fitted.decide(again).thresholds for k in ("play_fit_guard", "play_fit_misfit"))  # type: ignore[attr-defined]
    # a guard the misfit stays under keeps the fit
    loose = make_detector("observer", model, backlash_rad=play, still_start=False, play_fit_gap_m=0.005,
                          play_fit_guard=50.0)
    kept = loose.fit(motion)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(kept.forces.fn_n, again.forces.fn_n)
    assert loose.decide(kept).thresholds["play_fit_fell_back"] is False  # type: ignore[attr-defined]
    with pytest.raises(ContactError, match="guard"):
        make_detector("observer", model, play_fit_gap_m=0.005, play_fit_guard=0.0)
