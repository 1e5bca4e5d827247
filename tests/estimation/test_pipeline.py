"""Trial -> estimate on a contract MCAP with exact truth: fusion, robustness, contact kinematics."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cobra_twin.errors import EstimationError
from cobra_twin.estimation.eskf import EskfConfig, ImuArrays, run_eskf
from cobra_twin.estimation.evaluate import evaluate, reference_from_trial
from cobra_twin.estimation.pipeline import EstimateConfig, contact_measurements, estimate_trial
from cobra_twin.ingest import open_trial

from .trial_fixture import T_HEAD_IMU, write_trial


@pytest.fixture(scope="module")
def hard_trial(tmp_path_factory):
    """30 ms camera clock offset, frames 20-22 dropped, 0.5 s IMU outage at 4.0-4.5 s."""
    path = tmp_path_factory.mktemp("est") / "hard.mcap"
    write_trial(path, duration_s=8.0, cam_offset_s=0.030, drop_frames=(20, 21, 22), imu_gap_s=(4.0, 4.5))
    trial = open_trial(path)
    yield trial
    trial.images.close()


@pytest.fixture(scope="module")
def hard_vo(hard_trial):
    """VO of the hard trial, run once and shared (it is the slow part)."""
    from cobra_twin.estimation.pipeline import imu_from_trial, vo_from_trial
    from cobra_twin.estimation.vo import VoConfig

    _, t0_ns, _ = imu_from_trial(hard_trial)
    return vo_from_trial(hard_trial, VoConfig(), t0_ns)


def test_vo_imu_survives_offset_drops_and_imu_gap(hard_trial, hard_vo) -> None:
    res = estimate_trial(hard_trial, EstimateConfig(sensors=("imu", "vo")), vo=hard_vo)
    d = res.diagnostics()
    assert res.cam_imu_offset_estimated
    assert res.cam_imu_offset_s == pytest.approx(-0.030, abs=0.008)
    assert d["vo"]["dropped_frames"] == 3
    gaps = d["filter"]["imu_gaps"]
    assert len(gaps) == 1 and gaps[0][1] - gaps[0][0] == pytest.approx(0.5, abs=0.01)
    assert d["filter"]["measurements"]["relative_pose"]["accepted"] >= 0.95 * len(res.vo.steps)
    ref = reference_from_trial(hard_trial, "groundtruth")
    ev = evaluate(res.head, ref, clock_offset_s=0.0)
    assert ev.n_associated > 0.9 * ev.n_ref
    assert ev.ape_rmse_m < 0.02, ev
    imu_only = evaluate(estimate_trial(hard_trial, EstimateConfig(sensors=("imu",))).head, ref)
    assert imu_only.ape_rmse_m > 10 * ev.ape_rmse_m


def test_given_offset_is_used_not_estimated(hard_trial, hard_vo) -> None:
    res = estimate_trial(hard_trial, EstimateConfig(sensors=("imu", "vo"), cam_imu_offset_s=-0.03), vo=hard_vo)
    assert res.cam_imu_offset_s == -0.03 and not res.cam_imu_offset_estimated


def test_vo_alone_and_mocap_ablation(hard_trial, hard_vo) -> None:
    ref = reference_from_trial(hard_trial, "groundtruth")
    vo = estimate_trial(hard_trial, EstimateConfig(sensors=("vo",)), vo=hard_vo)
    assert vo.eskf is None and len(vo.head) == len(hard_trial.images)
    assert evaluate(vo.head, ref, clock_offset_s=-0.03).ape_rmse_m < 0.02
    mc = estimate_trial(hard_trial, EstimateConfig(sensors=("imu", "mocap")))
    assert evaluate(mc.head, ref, align="none", clock_offset_s=0.0).ape_rmse_m < 0.01  # mocap fixes the world


def test_unknown_or_impossible_sensor_sets(hard_trial) -> None:
    with pytest.raises(EstimationError, match="unknown sensor"):
        estimate_trial(hard_trial, EstimateConfig(sensors=("imu", "lidar")))
    with pytest.raises(EstimationError, match="include 'imu'"):
        estimate_trial(hard_trial, EstimateConfig(sensors=("vo", "contacts")))
    with pytest.raises(EstimationError, match="odometry"):
        estimate_trial(hard_trial, EstimateConfig(sensors=("imu", "odom")))


class _StaticSnake:
    """A Trial-like object: the robot lies still and straight, joints at zero."""

    source = "static-snake"

    def __init__(self, t_ns):
        self._t = t_ns

    def table(self, role):
        cols = {f"q_{i:02d}_rad": np.zeros(len(self._t)) for i in range(1, 12)}
        return pd.DataFrame({"t_ns": self._t, **cols})


def test_contact_kinematics_stops_imu_drift() -> None:
    """Static robot, biased IMU: IMU alone drifts; links in static contact pin the head."""
    rng = np.random.default_rng(4)
    n = 200 * 10
    t = np.arange(n) / 200.0
    R_wi = T_HEAD_IMU[:3, :3]  # head level in the world
    f = np.tile(R_wi.T @ [0, 0, 9.80665], (n, 1)) + [0.05, -0.04, 0.03] + rng.normal(0, 0.02, (n, 3))
    w = np.tile([0.002, -0.001, 0.003], (n, 1)) + rng.normal(0, 0.002, (n, 3))
    imu = ImuArrays(t, f, w)
    cfg = EskfConfig(static_init_s=0.0)  # no zero-velocity start: the contacts must do it
    free = run_eskf(imu, [], cfg, R0=R_wi)
    snake = _StaticSnake((t[::2] * 1e9).astype(np.int64))
    ms = contact_measurements(snake, imu, 0, T_HEAD_IMU, EstimateConfig(contact_rate_hz=20.0))
    assert len(ms) == 200
    pinned = run_eskf(imu, ms, cfg, R0=R_wi)
    drift_free = np.linalg.norm(free.p_m[-1])
    drift_pinned = np.linalg.norm(pinned.p_m[-1])
    assert drift_free > 1.0
    assert drift_pinned < 0.05
    assert (pinned.updates["accepted"]).mean() > 0.95
