"""Gait library: limits, periodicity, smooth start, the serpenoid formula, the hex-ring shape."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobra_twin.errors import ConfigError
from cobra_twin.model.spec import COBRA
from cobra_twin.sim.gaits import (
    GAITS,
    Gait,
    HexRingGait,
    SerpenoidGait,
    make_gait,
    smooth_ramp,
    with_params,
)

LIM = COBRA.joint_limit_rad
PITCH = list(COBRA.pitch_joint_indices())
YAW = list(COBRA.yaw_joint_indices())

angles = st.floats(min_value=0.0, max_value=math.radians(120.0))
signed = st.floats(min_value=-math.radians(90.0), max_value=math.radians(90.0))


@settings(max_examples=60, deadline=None)
@given(
    freq=st.floats(min_value=0.05, max_value=3.0),
    amp_yaw=angles,
    amp_pitch=angles,
    omega=st.floats(min_value=-math.pi, max_value=math.pi),
    phase=st.floats(min_value=-math.pi, max_value=math.pi),
    bias_yaw=signed,
    ramp=st.floats(min_value=0.0, max_value=5.0),
    t0=st.floats(min_value=0.0, max_value=100.0),
)
def test_serpenoid_within_limits_and_periodic(
    freq: float, amp_yaw: float, amp_pitch: float, omega: float, phase: float,
    bias_yaw: float, ramp: float, t0: float,
) -> None:  # fmt: skip
    g = SerpenoidGait("x", freq, amp_yaw, amp_pitch, omega, phase, bias_yaw_rad=bias_yaw, ramp_s=ramp)
    t = ramp + t0 + np.linspace(0.0, 1.0 / freq, 37)
    q = g.targets(t)
    assert q.shape == (t.size, COBRA.n_joints)
    assert np.all(np.abs(q) <= LIM + 1e-12)
    np.testing.assert_allclose(g.targets(t + 1.0 / freq), q, atol=1e-9)
    np.testing.assert_allclose(g.targets(t + 3.0 / freq), q, atol=1e-8)
    # the straight pose before the start; saturation reported exactly when it can occur
    np.testing.assert_array_equal(g.targets(np.array([-1.0])), 0.0)
    assert g.saturates == (amp_yaw + abs(bias_yaw) > LIM or amp_pitch > LIM)


@pytest.mark.parametrize("name", sorted(GAITS))
def test_every_registered_gait_within_limits_smooth_start(name: str) -> None:
    g = make_gait(name)
    assert isinstance(g, Gait)
    t = np.linspace(0.0, 30.0, 30001)
    q = g.targets(t)
    assert np.all(np.abs(q) <= LIM)
    np.testing.assert_array_equal(q[0], 0.0)  # starts straight
    # C2 start: first-sample velocity ~ 0; bounded acceleration everywhere
    dq = np.diff(q, axis=0) / np.diff(t)[:, None]
    assert np.abs(dq[0]).max() < 1e-3
    ddq = np.diff(dq, axis=0) / np.diff(t)[1:, None]
    assert np.abs(ddq).max() < 60.0
    if g.freq_hz > 0:
        period = 1.0 / g.freq_hz
        late = t[t > 10.0][:100]
        np.testing.assert_allclose(g.targets(late + period), g.targets(late), atol=1e-9)


def test_serpenoid_formula_by_hand() -> None:
    # gait1 at t = 5 s (after the 2 s ramp): theta_k = A sin(2 pi f t - Omega k + phi)
    g = make_gait("gait1")
    assert isinstance(g, SerpenoidGait)
    q = g.targets(np.array([5.0]))[0]
    f, om = 0.3, g.spatial_freq_rad
    for k in range(11):
        amp, phi = (math.radians(20), math.pi / 2) if k % 2 == 0 else (math.radians(40), 0.0)
        assert q[k] == pytest.approx(amp * math.sin(2 * math.pi * f * 5.0 - om * k + phi), abs=1e-12)


def test_paper_field_gait_amplitudes() -> None:
    for name, yaw, pitch in (("gait1", 40.0, 20.0), ("gait2", 60.0, 30.0)):
        q = make_gait(name).targets(np.linspace(3.0, 3.0 + 1 / 0.3, 2001))
        assert np.degrees(np.abs(q[:, YAW]).max()) == pytest.approx(yaw, abs=0.05)
        assert np.degrees(np.abs(q[:, PITCH]).max()) == pytest.approx(pitch, abs=0.05)


def test_wave_travels_head_to_tail() -> None:
    # the yaw joint k+2 reaches the crest joint k had, 2 Omega / (2 pi f) later
    g = make_gait("sidewinding", ramp_s=0.0)
    assert isinstance(g, SerpenoidGait)
    lag = 2 * g.spatial_freq_rad / (2 * math.pi * g.freq_hz)
    t = np.linspace(0.0, 2.0, 50)
    np.testing.assert_allclose(g.targets(t + lag)[:, 3], g.targets(t)[:, 1], atol=1e-12)


def test_lateral_rolling_bending_plane_spins() -> None:
    # Omega = 0, equal amplitudes, 90 deg offset: (yaw_k, pitch_k+1) sweeps a circle of radius A
    g = make_gait("lateral_rolling", ramp_s=0.0, spatial_freq_rad=0.0)
    assert isinstance(g, SerpenoidGait)
    q = g.targets(np.linspace(0.0, 2.0, 400))
    r = np.hypot(q[:, 1], q[:, 2])
    np.testing.assert_allclose(r, g.amp_yaw_rad, rtol=1e-12)
    ang = np.unwrap(np.arctan2(q[:, 2], q[:, 1]))
    assert abs(ang[-1] - ang[0]) == pytest.approx(2 * math.pi * g.freq_hz * 2.0, rel=1e-9)


def test_turn_bias_and_clipping() -> None:
    g = make_gait("lateral_undulation", turn_bias_deg=10.0, amp_yaw_deg=65.0)
    assert g.saturates  # 65 + 10 > 70: crests cut at the limit
    q = g.targets(np.linspace(5.0, 7.0, 1000))
    assert np.degrees(q[:, YAW].max()) == pytest.approx(70.0)
    assert np.degrees(q[:, YAW].mean()) == pytest.approx(10.0, abs=1.5)  # the bias turns
    np.testing.assert_array_equal(q[:, PITCH], 0.0)


def _planar_chain(q_pitch_rad: np.ndarray) -> tuple[np.ndarray, float]:
    """Points of the body folded in its pitch plane: head front, the 11 joints, tail rear.

    Independent of the twin's kinematics: each module a segment of module_length_m, the
    heading turning by each pitch joint's angle. Returns the (13, 2) points and the final
    heading, rad.
    """
    ell = COBRA.module_length_m
    pts = [np.zeros(2)]
    heading = 0.0
    for k in range(COBRA.n_modules):
        pts.append(pts[-1] + ell * np.array([math.cos(heading), math.sin(heading)]))
        if k < COBRA.n_joints:
            heading += q_pitch_rad[k]
    return np.array(pts), heading


def test_hex_ring_is_a_closed_regular_hexagon() -> None:
    g = make_gait("hex_ring")
    assert isinstance(g, HexRingGait) and g.latched and g.freq_hz == 0.0
    q = g.targets(np.array([10.0]))[0]
    np.testing.assert_allclose(q[PITCH], math.pi / 3)
    np.testing.assert_array_equal(q[YAW], 0.0)
    assert math.degrees(q[PITCH].sum()) == pytest.approx(360.0)
    pts, heading = _planar_chain(np.where(np.isin(np.arange(11), PITCH), q, 0.0))
    # head front meets tail rear (the latch) with the same heading: closed, no kink
    assert np.linalg.norm(pts[-1] - pts[0]) < 1e-12
    assert math.remainder(heading, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    corners = pts[[1, 3, 5, 7, 9, 11]]
    sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
    np.testing.assert_allclose(sides, 2 * COBRA.module_length_m)
    assert sides.sum() == pytest.approx(1.7)
    centre = corners.mean(axis=0)
    np.testing.assert_allclose(np.linalg.norm(corners - centre, axis=1), 2 * COBRA.module_length_m)


def test_hex_ring_closes_in_twin_kinematics() -> None:
    kin = pytest.importorskip("cobra_twin.model.kinematics")
    q = make_gait("hex_ring").targets(np.array([10.0]))[0]
    T = np.asarray(kin.link_poses(COBRA, q))
    ell = COBRA.module_length_m
    # the latch faces: the head's front (+L/2 from its centre frame) and the tail's rear
    # (-L from its frame at joint_11) coincide, and the two links are collinear there
    head_front = T[0] @ np.array([ell / 2, 0.0, 0.0, 1.0])
    tail_rear = T[-1] @ np.array([-ell, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(tail_rear[:3], head_front[:3], atol=1e-12)
    np.testing.assert_allclose(T[-1][:3, :3], T[0][:3, :3], atol=1e-12)
    # the six pitch joints (link frames 1, 3, .., 11) are the corners of a regular hexagon
    corners = T[[1, 3, 5, 7, 9, 11], :3, 3]
    sides = np.linalg.norm(np.roll(corners, -1, axis=0) - corners, axis=1)
    np.testing.assert_allclose(sides, 2 * ell, atol=1e-12)
    assert np.ptp(corners[:, 1]) < 1e-12  # planar: the ring stands in the body's x-z plane


def test_make_gait_errors_name_the_fix() -> None:
    with pytest.raises(ConfigError, match="unknown gait 'slither'.*gait1"):
        make_gait("slither")
    with pytest.raises(ConfigError, match="unknown parameter.*amp_roll_rad"):
        make_gait("gait1", amp_roll_deg=3)
    with pytest.raises(ConfigError, match="freq_hz=-1"):
        make_gait("gait2", freq_hz=-1.0)
    with pytest.raises(ConfigError, match="not both"):
        make_gait("gait2", amp_yaw_deg=3, amp_yaw_rad=0.1)
    with pytest.raises(ConfigError, match="1-D"):
        make_gait("gait1").targets(np.zeros((2, 2)))


def test_smooth_ramp_closed_form() -> None:
    t = np.array([-1.0, 0.0, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(smooth_ramp(t, 1.0), [0.0, 0.0, 0.5, 1.0, 1.0])
    assert smooth_ramp(np.array([0.25]), 1.0)[0] == pytest.approx(10 / 64 - 15 / 256 + 6 / 1024)


def test_with_params_copies_and_validates() -> None:
    g = make_gait("gait1")
    g2 = with_params(g, amp_yaw_deg=50.0, freq_hz=0.2)
    assert isinstance(g2, SerpenoidGait) and isinstance(g, SerpenoidGait)
    assert g2.amp_yaw_rad == pytest.approx(math.radians(50.0)) and g2.freq_hz == 0.2
    assert g.amp_yaw_rad == pytest.approx(math.radians(40.0))  # the original is untouched
    with pytest.raises(ConfigError, match="no parameter"):
        with_params(g, corner_deg=60.0)
    with pytest.raises(ConfigError, match="must be > 0"):
        with_params(g, freq_hz=0.0)


@pytest.mark.parametrize("ramp_s", [0.0, 1.5])
def test_still_start_holds_zero_then_is_the_same_gait_shifted(ramp_s: float) -> None:
    """still_s: exactly zero goals (lying straight and still) before it; afterwards the gait
    without a still part, shifted by still_s (phase and ramp counted from its end)."""
    still = make_gait("gait2", still_s=3.0, ramp_s=ramp_s, freq_hz=0.4)
    plain = make_gait("gait2", ramp_s=ramp_s, freq_hz=0.4)
    t_still = np.linspace(-1.0, 2.999, 400)
    np.testing.assert_array_equal(still.targets(t_still), 0.0)
    t = np.linspace(3.0, 12.0, 901)
    np.testing.assert_allclose(still.targets(t), plain.targets(t - 3.0), atol=1e-12)
    # by hand, after the ramp: yaw joint k = 1 at t = 3 + 5 s is A sin(2 pi f 5 - Omega)
    assert isinstance(still, SerpenoidGait)
    q = still.targets(np.array([8.0]))[0]
    assert q[1] == pytest.approx(math.radians(60.0) * math.sin(2 * math.pi * 0.4 * 5.0 - still.spatial_freq_rad))
    assert still.describe()["still_s"] == 3.0 and still.describe()["ramp_s"] == ramp_s
    with pytest.raises(ConfigError, match="still_s=-1"):
        make_gait("gait1", still_s=-1.0)
    with pytest.raises(ConfigError, match="unknown parameter.*still_s"):
        make_gait("hex_ring", still_s=1.0)
