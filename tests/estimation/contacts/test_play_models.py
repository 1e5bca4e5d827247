"""Closed-form checks of the link-angle models behind the gear play (``play_models``)."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.play_models import gear_torque, load_gated_angles, play_operator

PLAY = np.radians(6.0)
HALF = 0.5 * PLAY


def _reversing_shaft() -> np.ndarray:
    # the shaft turns +2 deg and back to -2 deg, inside the play (+-3 deg) of a link at 0
    s = np.radians(np.concatenate([np.linspace(0.0, 2.0, 20), np.linspace(2.0, -2.0, 40)]))
    return s[:, None]


def test_a_shaft_reversing_inside_the_play_at_zero_torque_leaves_the_link_still() -> None:
    q = _reversing_shaft()
    for link in (play_operator(q, PLAY, np.zeros(1)),
                 load_gated_angles(q, np.zeros_like(q), PLAY, 0.3, np.zeros(1))):
        np.testing.assert_array_equal(link, 0.0)


def test_a_shaft_past_the_play_drags_the_link_half_the_play_behind() -> None:
    q = np.radians(np.linspace(0.0, 10.0, 101))[:, None]
    link = play_operator(q, PLAY, np.zeros(1))
    dragged = q[:, 0] > HALF
    np.testing.assert_allclose(link[dragged, 0], q[dragged, 0] - HALF)
    np.testing.assert_array_equal(link[~dragged, 0], 0.0)


def test_a_large_torque_puts_the_link_on_the_loaded_side_and_it_stays_there() -> None:
    q = np.zeros((30, 2))
    tau = np.zeros((30, 2))
    tau[5:10, 0], tau[5:10, 1] = 2.0, -2.0  # a push each way, then the torque falls to zero
    link = load_gated_angles(q, tau, PLAY, 0.3, np.zeros(2))
    np.testing.assert_array_equal(link[:5], 0.0)
    np.testing.assert_allclose(link[5:, 0], -HALF)  # positive torque: the link behind the shaft
    np.testing.assert_allclose(link[5:, 1], +HALF)


def test_a_torque_below_the_gate_does_not_move_the_link() -> None:
    q = np.zeros((10, 1))
    link = load_gated_angles(q, np.full((10, 1), 0.29), PLAY, 0.3, np.zeros(1))
    np.testing.assert_array_equal(link, 0.0)


def test_without_a_start_the_play_is_centred_on_the_first_shaft_angle() -> None:
    q = np.full((5, 1), 0.1)
    np.testing.assert_allclose(play_operator(q, PLAY), 0.1)


def test_the_rotor_inertia_takes_out_the_shaft_acceleration_torque() -> None:
    t = np.linspace(0.0, 1.0, 101)
    q = (0.5 * 2.0 * t**2)[:, None]  # constant acceleration 2 rad/s^2
    tau = np.ones_like(q)
    out = gear_torque(t, q, tau, 0.01)
    np.testing.assert_allclose(out[2:-2], 1.0 - 0.02, atol=1e-9)
    assert gear_torque(t, q, tau, 0.0) is tau


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(ContactError, match="play"):
        play_operator(np.zeros((3, 1)), np.radians(25.0))
    with pytest.raises(ContactError, match="shape"):
        load_gated_angles(np.zeros((3, 1)), np.zeros((3, 2)), PLAY, 0.3)
    with pytest.raises(ContactError, match="inertia"):
        gear_torque(np.arange(3.0), np.zeros((3, 1)), np.zeros((3, 1)), -1.0)
