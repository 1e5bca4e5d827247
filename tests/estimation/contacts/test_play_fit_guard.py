"""The play fit's guard (``play_fit_guard``): back to the torque-sign angles where the loaded links
lie off one plane through the still start, and the fit's own misfit beside it (``play_fit.plane_misfit``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import make_detector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.isolate import IsolationConfig
from cobra_twin.estimation.contacts.play_fit import PlaneMisfit, fit_play, guard_statistic, plane_misfit, plane_residuals
from cobra_twin.estimation.contacts.play_fit_guard import falls_back, still_misfit
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.estimation.contacts.still import StillStart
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


def test_the_fits_own_misfit_falls_where_the_play_can_put_the_links_on_one_plane() -> None:
    """6 deg of play, the shaft 2.5 deg inside it: the fit lays every loaded link onto the
    plane (misfit 17 mm -> under 1 mm), far under one gap scatter."""
    model = ChainModel.from_spec(COBRA)
    shaft = _bent(40, 2.5)
    out = fit_play(model, _lying(shaft), shaft, np.ones((40, 12), bool), math.radians(6.0), IsolationConfig(), None,
                   0.005)
    assert out.misfit is not None and out.misfit.before_m > 0.01 and out.misfit.after_m < 1e-3
    stat = guard_statistic(out)
    assert stat is not None and stat < 0.2


def test_the_fits_own_misfit_stays_where_the_play_cannot_explain_the_heights() -> None:
    """0.5 deg of play, the shaft bent 5 deg: the loaded links stay centimetres off one plane
    after the fit (as on a rippled ground): several gap scatters. The guard's comparison:
    above it falls back, and so does NaN (nothing read); no guard keeps the fit."""
    model = ChainModel.from_spec(COBRA)
    shaft = _bent(40, 5.0)
    out = fit_play(model, _lying(shaft), shaft, np.ones((40, 12), bool), math.radians(0.5), IsolationConfig(), None,
                   0.005)
    stat = guard_statistic(out)
    assert out.misfit is not None and out.misfit.after_m > 0.02 and stat is not None and stat > 4.0
    assert falls_back(stat, 1.0) and not falls_back(stat, 10.0) and not falls_back(stat, None)
    # no still start or loaded links: nothing shows the ground one plane, a guard keeps the first pass
    assert falls_back(float("nan"), 1.0) and falls_back(None, 1.0) and not falls_back(float("nan"), None)


def test_the_misfit_is_the_robust_rms_about_each_samples_plane() -> None:
    h = np.array([[0.0, 0.002, -0.002, 9.0], [0.0, 0.01, 0.0, 0.0]])
    loaded = np.array([[True, True, True, False], [True, True, False, False]])  # the second: two links only
    r = plane_residuals(h, loaded)
    np.testing.assert_allclose(r, [0.0, 0.002, -0.002])
    m = plane_misfit([r], [r / 2])
    assert m.before_m == pytest.approx(1.4826 * 0.002) and m.after_m == pytest.approx(1.4826 * 0.001)
    assert m.n_samples == 3 and m.statistic("after", 0.001) == pytest.approx(1.4826)
    assert m.statistic("ratio", 0.001) == pytest.approx(0.5)
    assert np.isnan(plane_misfit([], []).after_m)
    with pytest.raises(ContactError, match="guard"):
        PlaneMisfit(0.0, 0.0, 0).statistic("nope", 0.005)


def _still_then_moving(tilt_deg: float, n: int = 400) -> MotionInput:
    """A straight robot lying still for 2 s, then two yaw joints swinging, its head pitched
    ``tilt_deg`` (a straight robot on a plane that tilt off level: its links' lowest points
    lie off one level plane; 0: on it), torques zero."""
    t = np.arange(n) * 0.01
    q = np.zeros((n, 11))
    move = t > 2.0
    q[move, 1] = 0.3 * np.sin(np.pi * (t[move] - 2.0))
    q[move, 3] = 0.3 * np.sin(np.pi * (t[move] - 2.0) + 1.0)
    a = math.radians(tilt_deg)
    R = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])
    z = np.zeros((n, 3))
    return MotionInput(t, q, np.gradient(q, t, axis=0), np.zeros_like(q), np.tile(R, (n, 1, 1)), z, z)


def test_the_still_starts_misfit_reads_the_grounds_shape() -> None:
    """Level: the straight still robot's loaded links lie on one plane (misfit ~0); pitched 3 deg
    they lie centimetres off a level one; without a straight still start nothing is read (NaN)."""
    model = ChainModel.from_spec(COBRA)
    play, iso = math.radians(6.0), IsolationConfig()
    still = StillStart(2.0, True, 0.01, hold_s=2.2)
    fn = np.full((400, 12), 10.0)  # every link carries load
    assert still_misfit(model, _still_then_moving(0.0), still, play, fn, iso, 3.0) < 1e-6
    assert 0.02 < still_misfit(model, _still_then_moving(3.0), still, play, fn, iso, 3.0) < 0.05
    assert np.isnan(still_misfit(model, _still_then_moving(3.0), StillStart(0.0, False, 0.01), play, fn, iso, 3.0))
    assert np.isnan(still_misfit(model, _still_then_moving(3.0), still, play, np.zeros((400, 12)), iso, 3.0))


def test_the_detector_falls_back_to_its_first_pass_only_with_the_guard() -> None:
    model = ChainModel.from_spec(COBRA)
    play = math.radians(6.0)
    for tilt, falls in ((0.0, False), (3.0, True)):
        motion = _still_then_moving(tilt)
        plain = make_detector("observer", model, backlash_rad=play)
        fitted = make_detector("observer", model, backlash_rad=play, play_fit_gap_m=0.005)
        guarded = make_detector("observer", model, backlash_rad=play, play_fit_gap_m=0.005, play_fit_guard=0.012)
        first, again, out = plain.fit(motion), fitted.fit(motion), guarded.fit(motion)  # type: ignore[attr-defined]
        assert not np.array_equal(again.forces.fn_n, first.forces.fn_n)  # the unguarded fit moved the forces
        np.testing.assert_array_equal(out.forces.fn_n, (first if falls else again).forces.fn_n)
        thr = guarded.decide(out).thresholds  # type: ignore[attr-defined]
        assert thr["play_fit_fell_back"] is falls and thr["play_fit_guard"] == 0.012
        assert (thr["play_fit_misfit"] > 0.012) is falls
        # no guard: the play fit's thresholds as before it, none of the guard's keys
        assert not {"play_fit_guard", "play_fit_misfit"} & set(fitted.decide(again).thresholds)  # type: ignore[attr-defined]
    with pytest.raises(ContactError, match="guard"):
        make_detector("observer", model, play_fit_gap_m=0.005, play_fit_guard=0.0)


def _moving_from_the_start(n: int = 400) -> MotionInput:
    """The same robot swinging from its first sample: no still start to read the ground by."""
    m = _still_then_moving(0.0, n + 200)
    rows = slice(200, 200 + n)
    return MotionInput(m.t_s[:n], m.q_rad[rows], m.dq_radps[rows], m.tau_nm[rows], m.R_world_head[rows],
                       m.w_world_radps[rows], m.v_world_mps[rows])


def test_without_a_still_start_the_guarded_detector_keeps_its_first_pass() -> None:
    """No straight still start: the guard has nothing that shows the ground one plane, so the
    guarded detector's forces are the plain detector's, bit for bit, and it says it fell back."""
    model = ChainModel.from_spec(COBRA)
    motion = _moving_from_the_start()
    plain = make_detector("observer", model, backlash_rad=math.radians(6.0))
    guarded = make_detector("observer", model, backlash_rad=math.radians(6.0), play_fit_gap_m=0.005,
                            play_fit_guard=0.012)
    first, out = plain.fit(motion), guarded.fit(motion)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(out.forces.fn_n, first.forces.fn_n)
    thr = guarded.decide(out).thresholds  # type: ignore[attr-defined]
    assert thr["play_fit_fell_back"] is True and np.isnan(thr["play_fit_misfit"])
