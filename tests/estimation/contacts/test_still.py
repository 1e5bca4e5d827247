"""The still start: found from the joint angles alone; a straight robot's links held down through it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.events import GapFusion, HysteresisConfig, fused_contact_state
from cobra_twin.estimation.contacts.detect import ResidualDetector
from cobra_twin.estimation.contacts.dynamics import ChainModel
from cobra_twin.estimation.contacts.inputs import backlash_corrected
from cobra_twin.estimation.contacts.residual import MotionInput
from cobra_twin.estimation.contacts.still import PLAY_BLEND_PERIODS, find_still_start, play_operator, play_operator_angles
from cobra_twin.model.spec import COBRA

T = np.round(np.arange(0.0, 8.0, 0.01), 6)


def _angles(still_s: float, rest_rad: float = 0.0, noise_rad: float = 1e-3, seed: int = 0) -> np.ndarray:
    """11 joints: resting at ``rest_rad`` (encoder noise) for ``still_s``, then a gait ramping up."""
    rng = np.random.default_rng(seed)
    tt = np.clip(T - still_s, 0.0, None)
    amp = np.radians(30.0) * np.clip(tt / 2.0, 0.0, 1.0)
    q = rest_rad + amp[:, None] * np.sin(2 * np.pi * 0.3 * tt[:, None] + np.arange(11)[None, :])
    return q + noise_rad * rng.standard_normal(q.shape)


def test_still_start_ends_when_the_gait_moves_the_joints() -> None:
    s = find_still_start(T, _angles(2.0))
    assert s.found and s.straight
    assert 2.0 <= s.end_s <= 2.25  # a ramp from zero amplitude: the joints leave the noise within 0.25 s


def test_no_still_start_when_the_log_begins_moving_and_a_bent_rest_is_not_straight() -> None:
    assert not find_still_start(T, _angles(0.0)).found
    bent = find_still_start(T, _angles(2.0, rest_rad=math.radians(20.0)))
    assert bent.found and not bent.straight


def test_links_held_down_through_the_still_start_then_free() -> None:
    n = len(T)
    fn = np.zeros((n, 3))  # the force fit puts no load on these links ...
    gap = np.full((n, 3), 0.05)  # ... and sees them high: every sample says "off"
    fusion = GapFusion(gap_mid_m=0.01, gap_scale_m=0.008, switch_cost=5.0)
    free, *_ = fused_contact_state(fn, gap, HysteresisConfig(), fusion)
    assert not free.any()
    down = T < 2.0
    held, *_ = fused_contact_state(fn, gap, HysteresisConfig(), fusion, down)
    assert held[down].all() and not held[~down].any()  # lift-off at the first sample after the still start


def test_links_held_until_a_shaft_has_turned_through_its_gear_play() -> None:
    q = _angles(2.0)
    play = math.radians(6.0)
    no_play = find_still_start(T, q)
    assert no_play.hold_s == no_play.end_s  # without play the links move with the shafts
    s = find_still_start(T, q, play_rad=play, play_fraction=1.0)
    assert s.end_s == no_play.end_s  # the still span itself does not depend on the play
    moved = np.flatnonzero((np.abs(q) > play).any(axis=1))
    assert abs(s.hold_s - T[moved[0]]) <= 0.02 and s.hold_s > s.end_s + 0.2  # rest: the noisy median
    half = find_still_start(T, q, play_rad=play, play_fraction=0.5)
    assert s.end_s < half.hold_s < s.hold_s


def _ramp_through_play(play: float, rest_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """One joint of a straight robot whose shaft rests at ``rest_rad`` inside the play, still
    for 2 s, then turning at 10 deg/s; (q (N, 1), the torque-sign model's angles (N, 1) with
    no torque: the shaft's own)."""
    q = (rest_rad + np.radians(10.0) * np.clip(T - 2.0, 0.0, None))[:, None]
    return q, q.copy()


def test_the_links_of_a_straight_still_start_stay_straight_until_the_shaft_meets_them() -> None:
    play, rest = math.radians(6.0), math.radians(-1.0)
    q, loaded = _ramp_through_play(play, rest)
    s = find_still_start(T, q, play_rad=play)
    assert s.found and s.straight
    blend = 1.0
    link = play_operator_angles(T, q, loaded, s, play, blend)
    # the link lies straight (0) while the shaft crosses the play: it meets the link at +b/2
    meets = 2.0 + (0.5 * play - rest) / np.radians(10.0)
    before = (T < meets - 0.02)
    assert np.allclose(link[before], 0.0) and not np.allclose(loaded[before & (T > s.end_s)], 0.0)
    # then it follows the shaft half the play behind, up to the hold
    driven = (T > meets + 0.02) & (T <= s.hold_s)
    assert driven.any() and np.allclose(link[driven, 0], q[driven, 0] - 0.5 * play)
    # handed over to the torque-sign model over ``blend`` s after the hold
    assert np.allclose(link[T >= s.hold_s + blend + 0.01], loaded[T >= s.hold_s + blend + 0.01])
    mid = np.argmin(np.abs(T - (s.hold_s + 0.5 * blend)))
    assert np.isclose(link[mid, 0], loaded[mid, 0] - 0.25 * play, atol=np.radians(0.1))


def test_the_play_operator_needs_a_straight_still_start_and_play() -> None:
    play = math.radians(6.0)
    q, loaded = _ramp_through_play(play, 0.0)
    s = find_still_start(T, q, play_rad=play)
    assert play_operator_angles(T, q, loaded, s, 0.0, 1.0) is loaded
    bent = find_still_start(T, q + math.radians(20.0), play_rad=play)
    assert not bent.straight and play_operator_angles(T, q, loaded, bent, play, 1.0) is loaded


def test_a_shaft_reversing_inside_the_play_leaves_the_operators_link_still() -> None:
    # the shaft turns +2 deg and back to -2 deg, inside the play (+-3 deg) of a link at 0
    q = np.radians(np.concatenate([np.linspace(0.0, 2.0, 20), np.linspace(2.0, -2.0, 40)]))[:, None]
    np.testing.assert_array_equal(play_operator(q, math.radians(6.0), np.zeros(1)), 0.0)


def test_a_shaft_past_the_play_drags_the_operators_link_half_the_play_behind() -> None:
    play = math.radians(6.0)
    q = np.radians(np.linspace(0.0, 10.0, 101))[:, None]
    link = play_operator(q, play, np.zeros(1))
    dragged = q[:, 0] > 0.5 * play
    np.testing.assert_allclose(link[dragged, 0], q[dragged, 0] - 0.5 * play)
    np.testing.assert_array_equal(link[~dragged, 0], 0.0)
    np.testing.assert_allclose(play_operator(np.full((5, 1), 0.1), play), 0.1)  # no start: the play centred
    with pytest.raises(ContactError, match="play"):
        play_operator(np.zeros((3, 1)), math.radians(25.0))
    with pytest.raises(ContactError, match="shape"):
        play_operator(np.zeros(3), play)


def test_the_detector_fits_a_straight_still_starts_links_through_the_play() -> None:
    """The force fit's angles: straight through the play taken up, not the shafts' (whose
    turning inside the play the torque-sign model, at zero torque, reads as the links')."""
    n, play = len(T), math.radians(6.0)
    q = np.zeros((n, 11))
    q[:, 4] = np.radians(10.0) * np.clip(T - 2.0, 0.0, None)
    z = np.zeros((n, 3))
    motion = MotionInput(T, q, np.gradient(q, T, axis=0), np.zeros((n, 11)), np.tile(np.eye(3), (n, 1, 1)), z, z)
    model = ChainModel.from_spec(COBRA)
    for periods, straight in ((PLAY_BLEND_PERIODS, True), (None, False)):
        det = ResidualDetector(model, backlash_rad=play, still_play_blend_periods=periods)
        fitted = det._play_taken_up(motion, backlash_corrected(motion, play)).q_rad
        crossing = (T > 2.05) & (T < 2.25)  # the shaft inside the play (it meets the link at 2.3 s)
        assert np.allclose(fitted[crossing, 4], 0.0) == straight
