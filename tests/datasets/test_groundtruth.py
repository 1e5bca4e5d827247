"""Ground truth of generated trials: centre of mass, servo truth, turn per cycle, still start.

Dataset-writing checks: they read the ground truth on purpose.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cobra_twin.datasets.groundtruth import com_m, heading_change_per_cycle_deg
from cobra_twin.datasets.trial import TrialConfig, TrialResult, draw_friction_asymmetry, generate_trial, run_hardware
from cobra_twin.errors import ConfigError, DatasetError
from cobra_twin.model.spec import COBRA
from cobra_twin.sim.recording import SimRun


@pytest.fixture(scope="module")
def trial() -> TrialResult:
    return generate_trial(TrialConfig(terrain="rigid", duration_s=4.0, seed=3, images=False))


def test_com_is_the_mass_weighted_link_centre_with_the_perturbed_masses(trial: TrialResult) -> None:
    gt, run = trial.recording.groundtruth, trial.run
    assert gt.com is not None
    masses = np.array(run.spec.module_masses_kg)
    assert np.ptp(masses) > 0.01  # the stand-in's own masses, not the nominal 0.60 kg each
    np.testing.assert_allclose(masses, np.array(COBRA.module_masses_kg) * trial.hardware.draw.mass_factor)
    # by hand, link by link, from the twin's links table
    ids = [f"{i:02d}" for i in range(12)]
    xyz = np.stack([run.links[[f"{a}_{n}_m" for a in "xyz"]].to_numpy() for n in ids], axis=1)
    by_hand = (xyz * masses[None, :, None]).sum(axis=1) / masses.sum()
    np.testing.assert_allclose(gt.com.position_m, by_hand, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(gt.com.t_ns, gt.head_pose.t_ns)  # the sim rate, 1 kHz
    assert 1e9 / np.median(np.diff(gt.com.t_ns)) == pytest.approx(1000.0)
    # the body lies on the ground: its centre of mass sits near the shell radius (5 cm) up
    assert 0.03 < gt.com.position_m[:, 2].min() and gt.com.position_m[:, 2].max() < 0.08
    # and it is not the head: the body's middle is some 0.8 m behind the head
    assert np.median(np.linalg.norm(gt.com.position_m[:, :2] - gt.head_pose.position_m[:, :2], axis=1)) > 0.5


def test_joint_truth_is_what_the_links_feel_and_the_encoders_sit_behind_the_play(trial: TrialResult) -> None:
    truth, log, run = trial.recording.groundtruth.joint_states, trial.servo_log, trial.run
    assert truth is not None and truth.names == tuple(f"joint_{k:02d}" for k in range(1, 12))
    jn = [f"{k:02d}" for k in range(1, 12)]
    np.testing.assert_array_equal(truth.position_rad, run.joints[[f"q_{n}_rad" for n in jn]].to_numpy())
    np.testing.assert_array_equal(truth.velocity_radps, run.joints[[f"dq_{n}_radps" for n in jn]].to_numpy())
    np.testing.assert_array_equal(truth.effort_nm, log.joint_torque_nm)  # one row per 1 ms step
    assert np.abs(truth.effort_nm).max() <= 10.0 + 1e-9  # the servo's peak torque, N m
    # /joint_states reads the servo shaft, which differs from the link by the play and the spring
    enc = trial.recording.joint_states
    k = np.searchsorted(truth.t_ns, enc.t_ns)
    np.testing.assert_array_equal(truth.t_ns[k], enc.t_ns)
    diff = np.abs(enc.position_rad - truth.position_rad[k])
    assert 0.001 < np.median(diff) < np.radians(10.0)
    # the power truth is the twin's own link-side joint power (every step recorded)
    p_truth = np.abs(truth.effort_nm * truth.velocity_radps).sum(axis=1)[2000:].mean()
    p_link = run.power["p_mech_abs_w"].to_numpy()[2000:].mean()
    assert p_truth == pytest.approx(p_link, rel=0.02) and p_truth > 1.0


@pytest.mark.parametrize(("log_format", "name"), [("mcap", "t.mcap"), ("ros2", "t_bag"), ("ros1", "t.bag")])
def test_every_writer_carries_com_and_servo_truth_and_ingest_decodes_them(
        trial: TrialResult, tmp_path: Path, log_format: str, name: str) -> None:
    from cobra_twin.datasets.bag_export import write_trial
    from cobra_twin.ingest.ingest import ingest_source
    from cobra_twin.ingest.readers import open_source

    src = open_source(write_trial(trial.recording, tmp_path / name, log_format))  # type: ignore[arg-type]
    try:
        tables = ingest_source(src).tables
    finally:
        src.close()
    com = tables["/groundtruth/com"]
    assert set(com.columns) == {"t_ns", "log_t_ns", "x_m", "y_m", "z_m"}
    assert com["t_ns"].dtype == np.int64
    gt = trial.recording.groundtruth
    np.testing.assert_array_equal(com["t_ns"].to_numpy(), gt.com.t_ns)  # type: ignore[union-attr]
    np.testing.assert_array_equal(com[["x_m", "y_m", "z_m"]].to_numpy(), gt.com.position_m)  # type: ignore[union-attr]
    js = tables["/groundtruth/joint_states"]
    np.testing.assert_array_equal(js["q_05_rad"].to_numpy(), gt.joint_states.position_rad[:, 4])  # type: ignore[union-attr]
    np.testing.assert_array_equal(js["dq_11_radps"].to_numpy(), gt.joint_states.velocity_radps[:, 10])  # type: ignore[union-attr]


def test_decode_by_role_names_the_servo_truth_effort_a_torque() -> None:
    """Under the role ``groundtruth_joint_states`` the effort is a torque column (N m), not the
    bus log's current column ``i_XX_a``."""
    from cobra_twin.ingest.decode import row_function

    fn = row_function("sensor_msgs/msg/JointState", role="groundtruth_joint_states")
    assert fn is not None

    class _Msg:
        class header:  # noqa: N801 - message field names
            class stamp:  # noqa: N801
                sec, nanosec = 2, 5

        name = ["joint_01", "joint_02"]
        position, velocity, effort = np.array([0.1, 0.2]), np.array([1.0, 2.0]), np.array([3.5, -4.0])

    row = fn(_Msg())[0]
    assert row == {"t_ns": 2_000_000_005, "q_01_rad": 0.1, "q_02_rad": 0.2, "dq_01_radps": 1.0,
                   "dq_02_radps": 2.0, "tau_01_nm": 3.5, "tau_02_nm": -4.0}


def _turning_run(turn_deg_per_s: float, period_s: float, duration_s: float) -> SimRun:
    """A rigid bent body turning at a constant rate about a moving centre (closed form)."""
    t = np.arange(0.0, duration_s + 1e-9, 0.01)
    s = np.linspace(-0.8, 0.8, 12)
    body = np.column_stack([s, 0.1 * np.sin(2.0 * s)])  # an S curve in its own frame
    cols: dict[str, np.ndarray] = {"t_s": t}
    yaw = np.radians(turn_deg_per_s) * t + 0.3 * np.sin(2 * np.pi * t / period_s)  # sways within a cycle
    for i in range(12):
        cols[f"x_{i:02d}_m"] = 0.05 * t + np.cos(yaw) * body[i, 0] - np.sin(yaw) * body[i, 1]
        cols[f"y_{i:02d}_m"] = 0.02 * t + np.sin(yaw) * body[i, 0] + np.cos(yaw) * body[i, 1]
        cols[f"z_{i:02d}_m"] = np.full_like(t, 0.05)
    empty = pd.DataFrame()
    return SimRun(t, empty, pd.DataFrame(cols), empty, empty, empty, None, {}, 0, COBRA, None)


def test_heading_change_per_cycle_of_a_closed_form_turn() -> None:
    run = _turning_run(turn_deg_per_s=-3.0, period_s=2.5, duration_s=11.0)
    turns = heading_change_per_cycle_deg(run, 2.5, 0.5)
    assert turns.shape == (4,)  # whole cycles in 0.5 .. 11 s
    np.testing.assert_allclose(turns, -7.5, atol=1e-9)  # 3 deg/s over 2.5 s, clockwise
    with pytest.raises(DatasetError, match="no whole"):
        heading_change_per_cycle_deg(run, 20.0, 0.5)
    np.testing.assert_allclose(com_m(run)[:, 2], 0.05)


def test_friction_asymmetry_is_drawn_per_trial_with_a_random_sign() -> None:
    draws = [draw_friction_asymmetry(s, 0.4, 0.6) for s in range(40)]
    assert all(0.4 <= abs(a) <= 0.6 for a in draws)
    assert 10 < sum(a > 0 for a in draws) < 30  # both signs
    assert draws == [draw_friction_asymmetry(s, 0.4, 0.6) for s in range(40)]  # seeded
    with pytest.raises(ConfigError, match="MIN <= MAX"):
        draw_friction_asymmetry(1, 0.6, 0.4)
    cfg = TrialConfig(friction_asymmetry=0.5)
    tilt = cfg.friction_tilt()
    assert tilt[-1] / tilt[0] == pytest.approx(math.exp(1.0))  # tail grips e^(2a) times the head
    assert math.prod(tilt) == pytest.approx(1.0)  # the mean (log) friction stays the trial's own
    with pytest.raises(ConfigError, match="friction asymmetry"):
        TrialConfig(friction_asymmetry=3.0)


def test_friction_asymmetry_turns_the_body_without_touching_the_commands() -> None:
    """gait2 on rigid ground at 0.4 Hz (the documented table's row): a = -0.5 turns the body
    counter-clockwise, +0.5 clockwise, each by several degrees per cycle more than without."""
    period = 2.5
    turns, commands = {}, {}
    for a in (-0.5, 0.0, 0.5):
        run, _, _ = run_hardware(TrialConfig(gait="gait2", freq_hz=0.4, duration_s=2.0 + 3 * period + 0.05,
                                             seed=1, images=False, friction_asymmetry=a))
        turns[a] = float(np.mean(heading_change_per_cycle_deg(run, period, 2.0 + period)))
        commands[a] = run.joints.filter(like="qcmd_").to_numpy()
    assert turns[-0.5] - turns[0.0] > 4.0
    assert turns[0.5] - turns[0.0] < -4.0
    np.testing.assert_array_equal(commands[-0.5], commands[0.0])
    np.testing.assert_array_equal(commands[0.5], commands[0.0])


def test_still_start_lies_still_and_is_not_in_the_metadata() -> None:
    res = generate_trial(TrialConfig(terrain="rigid", duration_s=3.0, seed=4, images=False, still_s=1.0, ramp_s=0.5))
    rec = res.recording
    t_s = (rec.joint_commands.t_ns - rec.joint_commands.t_ns[0]) * 1e-9
    cmd = rec.joint_commands.position_rad
    np.testing.assert_array_equal(cmd[t_s < 1.0], 0.0)  # straight and still
    assert np.abs(cmd[t_s > 1.6]).max() > math.radians(15.0)  # the gait, after the 0.5 s ramp
    assert np.all(np.abs(cmd[(t_s > 1.0) & (t_s < 1.05)]) < math.radians(0.5))  # ramping up from zero
    head = rec.groundtruth.head_pose
    t_h = (head.t_ns - head.t_ns[0]) * 1e-9
    still = head.position_m[(t_h > 0.3) & (t_h < 1.0)]
    assert np.ptp(still[:, :2], axis=0).max() < 2e-3  # the body does not move before the ramp
    assert not {"still_s", "ramp_s"} & set(rec.metadata)  # the analysis must find them itself
    assert (rec.extra["still_s"], rec.extra["ramp_s"]) == ("1", "0.5")
    with pytest.raises(ConfigError, match="leaves nothing"):
        TrialConfig(duration_s=3.0, still_s=3.0)
    with pytest.raises(ConfigError, match="still_s"):
        TrialConfig(gait="hex_ring", still_s=1.0)
