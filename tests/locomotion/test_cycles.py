"""Per-cycle figures in closed form: a straight body gliding and turning at known rates."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cobra_twin.errors import LocomotionError
from cobra_twin.locomotion import Run, com_from_kinematics, measure
from cobra_twin.locomotion.energy import electrical_power_w, energy_between_j
from cobra_twin.model.servo import ServoModel
from cobra_twin.model.spec import COBRA

FREQ = 0.25


def _run(v_mps: float = 0.1, yaw_rate_radps: float = 0.0, tau_nm: float = 0.5, dq_radps: float = 0.2,
         i_a: float = 0.8, duration_s: float = 30.0) -> Run:
    """A straight robot sliding sideways (+y in its frame) while turning, commanded with a wave."""
    t = np.arange(0.0, duration_s, 0.01)
    n = t.size
    yaw = yaw_rate_radps * t
    # the body moves sideways to its axis at v_mps: the velocity turns with the body
    vx, vy = -v_mps * np.sin(yaw), v_mps * np.cos(yaw)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * np.diff(t))])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * np.diff(t))])
    q = np.zeros((n, COBRA.n_joints))
    # head pose: the COM sits 0.85 m behind the head along the body axis (straight body)
    half = 0.5 * (COBRA.n_modules - 1) * COBRA.module_length_m
    head = np.column_stack([x + half * np.cos(yaw), y + half * np.sin(yaw), np.full(n, 0.05)])
    quat = np.column_stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)])
    com, links = com_from_kinematics(COBRA, q, head, quat)
    qcmd = 0.5 * np.sin(2 * math.pi * FREQ * t)[:, None] * np.ones((1, COBRA.n_joints))
    full = np.ones((n, COBRA.n_joints))
    return Run(name="glide", t_ns=(1_000_000_000 + t * 1e9).astype(np.int64), t0_ns=1_000_000_000,
               q_rad=q, dq_radps=dq_radps * full, qcmd_rad=qcmd, tau_nm=tau_nm * full, i_a=i_a * full,
               v_pack_v=np.full(n, 15.0), head_p_m=head, head_quat_xyzw=quat, com_m=com, link_p_m=links,
               pose_source="test", com_source="kinematics", mass_kg=COBRA.total_mass_kg)


def test_com_of_a_straight_body_is_its_middle() -> None:
    run = _run()
    np.testing.assert_allclose(run.com_m[0, :2], [0.0, 0.0], atol=1e-9)


def test_straight_glide_advances_speed_times_period() -> None:
    loc = measure(_run(v_mps=0.1))
    c = loc.cycles
    assert loc.summary.n_cycles >= 5
    np.testing.assert_allclose(c["com_advance_m"], 0.1 / FREQ, rtol=1e-6)
    np.testing.assert_allclose(c["head_advance_m"], 0.1 / FREQ, rtol=1e-6)  # no turn: head moves as the COM
    np.testing.assert_allclose(c["heading_change_deg"], 0.0, atol=1e-9)
    np.testing.assert_allclose(c["motion_angle_deg"], 90.0, atol=1e-6)  # sideways: sidewinding-like
    assert loc.summary.speed_mps == pytest.approx(0.1, rel=1e-6)


def test_turning_glide_keeps_the_com_advance_and_reports_the_turn() -> None:
    rate = math.radians(10.0) * FREQ  # 10 deg per cycle
    loc = measure(_run(v_mps=0.1, yaw_rate_radps=rate))
    c = loc.cycles
    arc = 0.1 / FREQ
    chord = 2 * (arc / math.radians(10.0)) * math.sin(math.radians(5.0))
    np.testing.assert_allclose(c["com_advance_m"], chord, rtol=1e-4)
    np.testing.assert_allclose(c["heading_change_deg"], 10.0, rtol=1e-4)
    # the head, 0.85 m out on the turning body, sweeps a longer arc than the centre of mass
    assert np.all(c["head_displacement_m"] > c["com_advance_m"] * 1.01)


def test_energy_and_cost_of_transport_in_closed_form() -> None:
    servo = ServoModel()
    run = _run(v_mps=0.1, tau_nm=0.5, dq_radps=0.2, i_a=0.8)
    # every joint turning at 0.2 rad/s (the angles the mechanical power differentiates)
    run = replace(run, q_rad=0.2 * run.t_s[:, None] * np.ones((1, COBRA.n_joints)))
    loc = measure(run, servo=servo)
    period = 1.0 / FREQ
    p_mech = COBRA.n_joints * 0.5 * 0.2
    np.testing.assert_allclose(loc.cycles["mech_energy_j"], p_mech * period, rtol=1e-6)
    r, ke = servo.params.array("r_ohm")[0], servo.params.array("ke_v_s_per_rad")[0]
    p_elec = COBRA.n_joints * (0.8 * (r * 0.8 + ke * 0.2) + servo.params.standby_current_a * 15.0)
    np.testing.assert_allclose(loc.cycles["elec_energy_j"], p_elec * period, rtol=1e-6)
    assert loc.summary.cot_mech_j_per_kg_m == pytest.approx(p_mech / (run.mass_kg * 0.1), rel=1e-6)
    assert loc.summary.cot_elec_j_per_kg_m == pytest.approx(p_elec / (run.mass_kg * 0.1), rel=1e-6)


def test_back_driven_servos_return_nothing() -> None:
    servo = ServoModel()
    p, logged = electrical_power_w(_run(i_a=-0.1, dq_radps=2.0), servo)
    assert logged
    np.testing.assert_allclose(p, COBRA.n_joints * servo.params.standby_current_a * 15.0, rtol=1e-9)


def test_energy_integral_honours_boundaries_between_samples() -> None:
    t = np.arange(0.0, 10.0, 0.1)
    assert energy_between_j(t, 2.0 * t, 1.05, 3.55) == pytest.approx(3.55 ** 2 - 1.05 ** 2, rel=1e-9)


def test_duty_factor_per_cycle_from_contact_states() -> None:
    run = _run()
    state = np.zeros((len(run.t_ns), COBRA.n_modules), dtype=bool)
    state[:, :3] = True  # three of twelve links always down
    loc = measure(run, contacts=state)
    np.testing.assert_allclose(loc.cycles["duty_factor"], 0.25)
    assert loc.summary.duty_factor == pytest.approx(0.25)


def test_mechanical_power_is_taken_in_the_gait_band() -> None:
    """Chatter far above the gait (a 45 Hz rattle on angle and torque) adds no mechanical power."""
    run = _run(tau_nm=0.5)
    t = run.t_s
    slow_q = 0.3 * np.sin(2 * math.pi * FREQ * t)
    rattle = 0.01 * np.sin(2 * math.pi * 45.0 * t)
    ones = np.ones((1, COBRA.n_joints))
    clean = replace(run, q_rad=slow_q[:, None] * ones, tau_nm=0.5 * ones.repeat(t.size, 0))
    noisy = replace(clean, q_rad=(slow_q + rattle)[:, None] * ones,
                    tau_nm=(0.5 + 0.3 * np.sin(2 * math.pi * 45.0 * t))[:, None] * ones)
    e_clean = measure(clean).cycles["mech_energy_j"].to_numpy()
    e_noisy = measure(noisy).cycles["mech_energy_j"].to_numpy()
    expected = COBRA.n_joints * 0.5 * 0.3 * 2 * math.pi * FREQ * (2 / math.pi) / FREQ  # |cos| averages 2/pi
    np.testing.assert_allclose(e_clean, expected, rtol=0.01)
    np.testing.assert_allclose(e_noisy, e_clean, rtol=0.01)


def test_com_blockwise_is_the_whole_array_result_bit_for_bit() -> None:
    """The kinematics run a block of samples at a time: any block size gives the same numbers."""
    rng = np.random.default_rng(3)
    n = 50
    q = rng.uniform(-1.0, 1.0, (n, COBRA.n_joints))
    head = rng.normal(0.0, 1.0, (n, 3))
    quat = rng.normal(0.0, 1.0, (n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    whole = com_from_kinematics(COBRA, q, head, quat, block=n)
    for block in (1, 7, 49):
        parts = com_from_kinematics(COBRA, q, head, quat, block=block)
        assert np.array_equal(parts[0], whole[0]) and np.array_equal(parts[1], whole[1])
    with pytest.raises(LocomotionError):
        com_from_kinematics(COBRA, q, head, quat, block=0)


def test_power_blockwise_is_the_whole_array_result_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    """The powers are summed a block of samples at a time and the band filter runs a few joints at
    a time: the numbers are those of the whole arrays (filtfilt along the samples, then the sums)."""
    from scipy.signal import butter, filtfilt

    import cobra_twin.locomotion.energy as energy

    rng = np.random.default_rng(5)
    base = _run(duration_s=3.0)
    n, j = base.q_rad.shape
    run = replace(base, q_rad=rng.normal(0.0, 0.5, (n, j)), tau_nm=rng.normal(0.0, 1.0, (n, j)),
                  i_a=rng.normal(0.0, 0.8, (n, j)), dq_radps=rng.normal(0.0, 2.0, (n, j)))
    servo = ServoModel()
    b, a = butter(2, 4.0 / (0.5 / float(np.median(np.diff(run.t_s)))))  # as the band's filter
    tau, q = filtfilt(b, a, run.tau_nm, axis=0), filtfilt(b, a, run.q_rad, axis=0)
    whole_mech = np.abs(tau * np.gradient(q, run.t_s, axis=0)).sum(axis=1)
    winding = np.maximum(servo.applied_voltage_v(run.i_a, run.dq_radps) * run.i_a, 0.0)
    whole_elec = (winding + servo.standby_power_w(run.v_pack_v[:, None])).sum(axis=1)
    for block, joints in ((7, 1), (64, 3), (n, j)):
        monkeypatch.setattr(energy, "POWER_BLOCK_ROWS", block)
        monkeypatch.setattr(energy, "JOINTS_PER_PASS", joints)
        assert np.array_equal(energy.mechanical_power_w(run, 4.0), whole_mech), (block, joints)
        assert np.array_equal(energy.electrical_power_w(run, servo)[0], whole_elec), block
