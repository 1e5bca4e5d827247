"""Evaluation against evo's own published numbers on its ROS_example.bag, TUM round trip."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cobra_twin.errors import EstimationError
from cobra_twin.estimation.evaluate import (
    estimate_clock_offset,
    evaluate,
    export_tum_pair,
    path_length_m,
    path_step_m,
    position_noise_sigma_m,
)
from cobra_twin.estimation.trajectory import Trajectory, read_tum

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
BAG = DATA / "evo" / "ROS_example.bag"


def _read_pose_topics(path: Path) -> dict[str, Trajectory]:
    """PoseStamped topics of a ROS 1 bag read with rosbags directly (header stamps)."""
    from rosbags.highlevel import AnyReader

    rows: dict[str, list[list[float]]] = {}
    with AnyReader([path]) as reader:
        for conn, _t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            st, p, q = msg.header.stamp, msg.pose.position, msg.pose.orientation
            rows.setdefault(conn.topic, []).append(
                [st.sec + st.nanosec * 1e-9, p.x, p.y, p.z, q.x, q.y, q.z, q.w]
            )
    out = {}
    for topic, r in rows.items():
        a = np.asarray(r)
        out[topic.strip("/")] = Trajectory(a[:, 0], a[:, 1:4], a[:, 4:8], topic.strip("/"))
    return out


@pytest.fixture(scope="module")
def ros_example() -> dict[str, Trajectory]:
    if not BAG.exists():
        pytest.skip(f"{BAG} not present")
    return _read_pose_topics(BAG)


@pytest.mark.parametrize(("topic", "rmse_m"), [("S-PTAM", 6.3167), ("ORB-SLAM", 5.5099)])
def test_ape_reproduces_evo_on_ros_example(ros_example, topic, rmse_m) -> None:
    ref = ros_example["groundtruth"]
    ev = evaluate(ros_example[topic], ref, max_diff_s=0.01, align="se3", clock_offset_s=0.0)
    assert ev.ape_rmse_m == pytest.approx(rmse_m, abs=5e-5)
    assert 0 < ev.n_associated <= min(ev.n_est, ev.n_ref)
    assert ev.n_ref == 12765
    assert ev.scale == pytest.approx(1.0, abs=1e-9)


def test_exported_tum_gives_same_number_with_evo_cli(ros_example, tmp_path) -> None:
    ref = ros_example["groundtruth"]
    est = ros_example["ORB-SLAM"]
    ev = evaluate(est, ref, clock_offset_s=0.0)
    ref_txt, est_txt = export_tum_pair(est, ref, tmp_path)
    assert len(read_tum(est_txt)) == len(est)
    evo_ape = Path(sys.executable).with_name("evo_ape")
    out = subprocess.run(
        [str(evo_ape), "tum", str(ref_txt), str(est_txt), "-a", "--no_warnings"],
        capture_output=True, text=True, check=True, timeout=120,
    ).stdout
    line = next(s for s in out.splitlines() if s.strip().startswith("rmse"))
    assert float(line.split()[-1]) == pytest.approx(ev.ape_rmse_m, abs=1e-4)


def _circle(t_s: np.ndarray) -> Trajectory:
    """A body moving on a wobbly circle with varying yaw rate (angular speed not constant)."""
    yaw = 0.5 * t_s + 0.3 * np.sin(1.7 * t_s)
    p = np.column_stack([np.cos(0.4 * t_s), np.sin(0.4 * t_s), 0.1 * np.sin(t_s)])
    q = Rotation.from_euler("zyx", np.column_stack([yaw, 0.2 * np.sin(2.3 * t_s), 0 * t_s])).as_quat()
    return Trajectory(t_s, p, q, "circle")


def test_clock_offset_recovered_and_applied() -> None:
    ref = _circle(np.arange(0.0, 15.0, 1 / 120))
    true = _circle(np.arange(0.0, 15.0, 1 / 30))
    est = true.shifted(-0.030)  # estimate clock runs 30 ms behind
    assert estimate_clock_offset(est, ref, method="xcorr") == pytest.approx(0.030, abs=2e-3)
    assert estimate_clock_offset(est, ref, max_offset_s=0.1) == pytest.approx(0.030, abs=2e-3)
    ev = evaluate(est, ref, clock_offset_s="auto", max_offset_s=0.1, max_diff_s=0.005)
    assert ev.clock_offset_estimated
    assert ev.n_associated == len(est) - 1 or ev.n_associated == len(est)
    assert ev.ape_rmse_m < 2e-3
    ev0 = evaluate(est, ref, clock_offset_s=0.0, max_diff_s=0.01)
    assert ev0.ape_rmse_m > 5 * ev.ape_rmse_m


def test_no_overlap_is_a_clear_error() -> None:
    a = _circle(np.arange(0.0, 5.0, 0.1))
    b = a.shifted(100.0)
    with pytest.raises(EstimationError, match="association failed"):
        evaluate(a, b)


def _straight_mocap(noise_m: float, seed: int = 0) -> Trajectory:
    """2.3 m along x in 21.5 s at 120 Hz (0.107 m/s), ``noise_m`` of white noise per axis."""
    t = np.arange(0.0, 21.5, 1 / 120)
    p = np.column_stack([2.3 * t / t[-1], 0.2 + 0 * t, 0.05 + 0 * t])
    p = p + np.random.default_rng(seed).normal(0.0, noise_m, p.shape)
    return Trajectory(t, p, np.tile([0.0, 0.0, 0.0, 1.0], (len(t), 1)), "mocap")


def test_noisy_straight_path_keeps_its_length() -> None:
    from evo.core.trajectory import PosePath3D

    ref = _straight_mocap(1e-3)
    # what evo's path_length (every increment summed) makes of it: the figure that was divided by
    evo_len = PosePath3D(positions_xyz=ref.p_xyz_m, orientations_quat_wxyz=np.tile([1.0, 0, 0, 0], (len(ref), 1)))
    assert evo_len.path_length == pytest.approx(6.1, abs=0.15)
    assert position_noise_sigma_m(ref.p_xyz_m) == pytest.approx(1e-3, rel=0.05)
    assert path_step_m(ref.p_xyz_m) == pytest.approx(0.02, rel=0.05)
    assert path_length_m(ref.p_xyz_m) == pytest.approx(2.3, rel=0.02)
    for seed in (1, 2, 3):  # not one lucky draw
        assert path_length_m(_straight_mocap(1e-3, seed).p_xyz_m) == pytest.approx(2.3, rel=0.02)


def test_clean_circle_keeps_its_length() -> None:
    th = np.linspace(0.0, 2 * np.pi, 30 * 120)
    for radius_m in (0.3, 1.0):
        p = np.column_stack([radius_m * np.cos(th), radius_m * np.sin(th), 0 * th])
        assert path_step_m(p) == pytest.approx(0.001)  # clean: the 1 mm floor
        assert path_length_m(p) == pytest.approx(2 * np.pi * radius_m, rel=0.01)
    # the wobbly 3-D circle of the offset tests: against the finely sampled arc length
    t = np.arange(0.0, 15.0, 1 / 120)
    p = _circle(t).p_xyz_m
    fine = _circle(np.linspace(0.0, t[-1], 200_000)).path_length_m
    assert path_length_m(p) == pytest.approx(fine, rel=0.01)
    assert fine > 6.0


def test_standing_still_measures_no_distance() -> None:
    p = np.random.default_rng(4).normal(0.0, 1e-3, (30 * 120, 3)) + [1.0, 2.0, 0.1]
    assert np.linalg.norm(np.diff(p, axis=0), axis=1).sum() > 8.0  # 30 s of noise, summed
    assert path_length_m(p) < 0.01
    with pytest.raises(EstimationError, match="min_step_m"):
        path_length_m(p, 0.0)


def test_ape_percent_divides_by_the_noise_proof_length() -> None:
    ref = _straight_mocap(1e-3)
    clean = _straight_mocap(0.0)
    # a 30 Hz estimate 1 cm to the side: the length comes from the 120 Hz reference all the same
    est = Trajectory(clean.t_s[::4], clean.p_xyz_m[::4] + [0.0, 0.01, 0.0], clean.quat_xyzw[::4], "est")
    ev = evaluate(est, ref, align="none", max_diff_s=1e-6)
    assert ev.n_associated == len(est)
    assert ev.path_length_ref_m == pytest.approx(2.3, rel=0.02)
    assert ev.path_length_step_m == pytest.approx(0.02, rel=0.05)
    # evo's APE: 1 cm offset plus 1 mm noise per axis, rms sqrt(1e-4 + 3e-6)
    assert ev.ape_rmse_m == pytest.approx(np.sqrt(1e-4 + 3e-6), rel=0.03)
    assert ev.ape_rmse_percent_of_distance == pytest.approx(100 * ev.ape_rmse_m / ev.path_length_ref_m)
    assert ev.ape_rmse_percent_of_distance == pytest.approx(0.44, abs=0.01)


def test_evo_poses_are_evos_own_bit_for_bit() -> None:
    """The SE(3) poses the association fills in are those evo derives pose by pose
    (quaternion_matrix), to the last bit: unit, slightly unnormalised, large and near-zero
    quaternions, whatever their memory alignment; and a copy keeps them."""
    from evo.core import lie_algebra as lie
    from evo.core import transformations as tr

    from cobra_twin.estimation.trajectory import evo_copy, evo_poses_se3, to_evo, with_evo_poses

    rng = np.random.default_rng(5)
    q = rng.standard_normal((4000, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    q[:1000] *= 1.0 + 1e-7 * rng.standard_normal((1000, 1))
    q[1000:1010] *= 1e3
    q[1010:1012] = 1e-9
    p = rng.standard_normal((4000, 3))
    want = np.array([lie.se3(lie.so3_from_se3(tr.quaternion_matrix(x)), y) for x, y in zip(q, p, strict=True)])
    got = evo_poses_se3(q, p)
    assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    buf = np.empty(q.size + 2)  # the same quaternions 16 bytes off their alignment
    shifted = buf[2:].reshape(q.shape)
    shifted[:] = q
    assert np.array_equal(evo_poses_se3(shifted, p).view(np.uint64), want.view(np.uint64))
    traj = with_evo_poses(to_evo(Trajectory(np.arange(4000) * 0.01, p, np.roll(q, -1, axis=1), "t")))
    assert traj.name == "t" and np.array_equal(np.array(traj.poses_se3), want)
    twin = evo_copy(traj)
    twin.transform(np.diag([1.0, -1.0, -1.0, 1.0]))
    assert np.array_equal(np.array(traj.poses_se3), want) and not np.array_equal(np.array(twin.poses_se3), want)
    assert np.array_equal(twin.timestamps, traj.timestamps) and twin.timestamps is not traj.timestamps
