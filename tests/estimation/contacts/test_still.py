"""The still start: found from the joint angles alone; a straight robot's links held down through it."""

from __future__ import annotations

import math

import numpy as np

from cobra_twin.estimation.contacts.events import GapFusion, HysteresisConfig, fused_contact_state
from cobra_twin.estimation.contacts.still import find_still_start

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
