"""The rotor's inertia taken out of the torque in the play models' scoring (``score_play``)."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.score_play import gear_torque


def test_the_rotor_inertia_takes_out_the_shaft_acceleration_torque() -> None:
    t = np.linspace(0.0, 1.0, 101)
    q = (0.5 * 2.0 * t**2)[:, None]  # constant acceleration 2 rad/s^2
    tau = np.ones_like(q)
    out = gear_torque(t, q, tau, 0.01)
    np.testing.assert_allclose(out[2:-2], 1.0 - 0.02, atol=1e-9)
    assert gear_torque(t, q, tau, 0.0) is tau
    with pytest.raises(ContactError, match="inertia"):
        gear_torque(np.arange(3.0), np.zeros((3, 1)), np.zeros((3, 1)), -1.0)
