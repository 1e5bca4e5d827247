"""Hardware stand-in: draws, the perturbed servo against closed forms, and inside the twin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobra_twin.datasets.hardware import (
    HardwareConfig,
    PerturbedServo,
    draw_hardware,
    make_hardware,
)
from cobra_twin.errors import ConfigError
from cobra_twin.model.spec import COBRA

DT = 1e-3


def drive_load(servo: PerturbedServo, goal: np.ndarray, load_inertia: float, load_damping: float,
               q0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Run one joint's servo against a link of inertia J and viscous drag b (semi-implicit Euler).

    Returns the link angle and rate per step, (N,) each.
    """
    n = goal.size
    servo.reset(1, DT, np.random.default_rng(0))
    q, dq = q0, 0.0
    qs, dqs = np.empty(n), np.empty(n)
    dgoal = np.gradient(goal, DT)
    for i in range(n):
        qs[i], dqs[i] = q, dq
        tau = servo.torque_nm(goal[i:i + 1], dgoal[i:i + 1], np.array([q]), np.array([dq]))[0]
        dq = (dq + DT * tau / load_inertia) / (1.0 + DT * load_damping / load_inertia)
        q += DT * dq
    return qs, dqs


def one_joint(config: HardwareConfig, backlash_deg: float, stiffness: float) -> PerturbedServo:
    draw = draw_hardware(config, COBRA)._replace(
        backlash_rad=np.array([math.radians(backlash_deg)]), stiffness_nm_per_rad=np.array([stiffness]),
        coulomb_nm=np.array([0.15]), viscous_nm_s_per_rad=np.array([0.05]))
    return PerturbedServo(config, draw)


def test_draws_are_seeded_and_within_documented_ranges() -> None:
    a, b, c = (draw_hardware(HardwareConfig(seed=s)) for s in (1, 1, 2))
    deg = np.degrees(a.backlash_rad)
    assert deg.shape == (11,) and np.all((deg >= 2.0) & (deg <= 10.0))
    assert deg.max() - deg.min() > 2.0  # spread, not one value
    np.testing.assert_array_equal(a.backlash_rad, b.backlash_rad)
    assert np.any(a.backlash_rad != c.backlash_rad)
    assert a.mass_factor.shape == (12,) and 0.85 < a.mass_factor.min() and a.mass_factor.max() < 1.15
    assert np.all(a.coulomb_nm > 0) and np.std(np.log(a.coulomb_nm)) > 0.1
    nominal = draw_hardware(HardwareConfig.nominal())
    assert np.all(nominal.backlash_rad == 0) and np.all(nominal.mass_factor == 1.0)
    with pytest.raises(ConfigError, match="backlash"):
        HardwareConfig(backlash_min_deg=5.0, backlash_max_deg=3.0)


def test_make_hardware_spreads_masses_and_friction() -> None:
    hw = make_hardware(HardwareConfig(seed=3))
    masses = np.array(hw.spec.module_masses_kg)
    np.testing.assert_allclose(masses, 0.60 * hw.draw.mass_factor)
    assert np.std(masses) > 0.002
    np.testing.assert_allclose(hw.servo_params.array("coulomb_nm"), hw.draw.coulomb_nm)
    assert len(hw.link_mu_scale) == 12 and hw.latch_offset_xyz_m != (0.0, 0.0, 0.0)


def test_link_trails_shaft_by_half_the_play_plus_spring_deflection() -> None:
    # goal ramps at 0.5 rad/s; a viscous load b needs torque b v: at steady state the
    # coupling k (slack) = b v with slack = (shaft - q) - play / 2
    cfg = HardwareConfig(lag_s=0.0, lag_tau_s=0.0, command_rate_hz=0.0, coupling_damping_nm_s_per_rad=0.0)
    servo = one_joint(cfg, backlash_deg=8.0, stiffness=150.0)
    v, b = 0.5, 4.0
    goal = v * np.arange(3000) * DT
    q, dq = drive_load(servo, goal, load_inertia=0.01, load_damping=b)
    log = servo.log()
    gap = log.shaft_rad[-500:, 0] - q[-500:]
    expected = math.radians(8.0) / 2 + b * v / 150.0
    np.testing.assert_allclose(gap, expected, atol=2e-3)
    np.testing.assert_allclose(dq[-500:], v, rtol=1e-2)  # the integrator still settles
    # motor torque = link torque + gear friction at the shaft rate (current sensor truth)
    np.testing.assert_allclose(log.motor_torque_nm[-500:, 0], b * v + 0.15 * np.tanh(v / 0.02) + 0.05 * v,
                               rtol=0.02)


def test_goal_goes_through_hold_delay_and_first_order_lag() -> None:
    cfg = HardwareConfig(lag_s=0.008, lag_tau_s=0.015, command_rate_hz=100.0)
    servo = one_joint(cfg, backlash_deg=0.0, stiffness=150.0)
    goal = np.where(np.arange(200) >= 5, 0.2, 0.0)  # step at 5 ms, seen at the 10 ms bus write
    drive_load(servo, goal, load_inertia=0.01, load_damping=1.0)
    g = servo.log().goal_rad[:, 0]
    assert np.all(g[:18] == 0.0)  # written at 10 ms, plus 8 ms delay
    k = np.arange(18, 200)
    alpha = 1 - math.exp(-DT / 0.015)
    np.testing.assert_allclose(g[k], 0.2 * (1 - (1 - alpha) ** (k - 17)), rtol=1e-9)


def test_stiff_pid_pole_is_stable_at_1khz() -> None:
    # Kd / J = 30 / 5e-3 = 6000 1/s: explicit Euler at 1 kHz would diverge
    servo = one_joint(HardwareConfig(), backlash_deg=6.0, stiffness=150.0)
    t = np.arange(5000) * DT
    goal = 0.6 * np.sin(2 * np.pi * 0.4 * t)
    q, _ = drive_load(servo, goal, load_inertia=0.004, load_damping=0.5)
    assert np.all(np.isfinite(q))
    assert np.max(np.abs(q[2000:] - goal[2000:])) < math.radians(10.0)
    assert np.max(np.abs(servo.log().motor_torque_nm)) <= 10.0


def test_saturated_servo_holds_the_limit_without_chatter() -> None:
    """A 1 rad goal step against a heavy drag (20 N m s/rad: following it would take 30 N m):
    once the play is taken up the motor sits at +10 N m, never flipping to -10 N m from one
    step to the next (the explicit saturation test used to let the 6000/s pole overshoot
    into a 1 kHz bang-bang), and the link still gets there."""
    servo = one_joint(HardwareConfig(), backlash_deg=6.0, stiffness=150.0)
    goal = np.full(3000, 1.0)
    q, _ = drive_load(servo, goal, load_inertia=0.05, load_damping=20.0)
    tau = servo.log().motor_torque_nm[:, 0]
    assert np.all(tau[60:1000] == pytest.approx(10.0))  # the limit, held
    flips = np.sum(np.abs(np.diff(tau)) > 15.0)  # +-10 N m from one step to the next
    assert flips == 0
    assert abs(q[-1] - 1.0) < math.radians(3.0)


def test_in_the_twin_the_motor_torque_is_the_load_not_chatter() -> None:
    """During a gait, what the current sensor sees (motor torque) differs from the torque the
    link feels only by the shaft's inertia and the gear friction: well under 1 N m RMS (the
    coupling torques are 0.5-2.5 N m RMS), and the servo is rarely at its limit."""
    from cobra_twin.datasets.trial import TrialConfig, run_hardware

    _, _, log = run_hardware(TrialConfig(terrain="rigid", duration_s=3.0, seed=2, images=False))
    diff = log.motor_torque_nm - log.joint_torque_nm
    assert np.sqrt(np.mean(diff[500:] ** 2, axis=0)).max() < 1.0
    assert np.mean(np.abs(log.motor_torque_nm) >= 9.99) < 0.02


def test_in_the_twin_encoder_and_link_differ_within_the_play_and_spring() -> None:
    from cobra_twin.datasets.trial import TrialConfig, run_hardware

    run, hw, log = run_hardware(TrialConfig(terrain="rigid", duration_s=3.0, seed=2, images=False))
    q_link = run.joints[[f"q_{i:02d}_rad" for i in range(1, 12)]].to_numpy()
    gap = np.abs(log.shaft_rad - q_link)
    limit = hw.draw.backlash_rad / 2 + np.max(np.abs(log.joint_torque_nm), axis=0) / hw.draw.stiffness_nm_per_rad
    assert np.all(gap <= limit + 1e-3)
    assert np.max(gap) > math.radians(1.0)  # the encoder does not see the true link angle
    np.testing.assert_allclose(run.joints[[f"tau_{i:02d}_nm" for i in range(1, 12)]].to_numpy(),
                               log.joint_torque_nm, atol=1e-12)


def test_nominal_stand_in_runs_stably_in_the_twin() -> None:
    from cobra_twin.datasets.trial import TrialConfig, run_hardware

    run, hw, log = run_hardware(TrialConfig(terrain="rigid", duration_s=2.0, seed=1, images=False,
                                            hardware=HardwareConfig.nominal()))
    q_link = run.joints[[f"q_{i:02d}_rad" for i in range(1, 12)]].to_numpy()
    assert np.all(np.isfinite(q_link))
    # no play, stiff housing: encoder and link agree to the spring deflection (< 10 N m / 1000)
    assert np.max(np.abs(log.shaft_rad - q_link)) < 0.011
