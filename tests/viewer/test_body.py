"""The capsules' geometry on poses whose answer is known, and the image subsampling."""

from __future__ import annotations

import numpy as np
import pytest

from cobra_twin.errors import ReportError
from cobra_twin.locomotion.run import Run
from cobra_twin.model.kinematics import matrix_from_quat_xyzw
from cobra_twin.model.spec import COBRA
from cobra_twin.viewer.body import capsule_poses, nearest_rows, points_under
from cobra_twin.viewer.recording import image_frames


def _run(q: np.ndarray, yaw_rad: float = 0.0, n_links: int = COBRA.n_modules) -> Run:
    n = q.shape[0]
    quat = np.tile([0.0, 0.0, np.sin(yaw_rad / 2), np.cos(yaw_rad / 2)], (n, 1))
    return Run(name="t", t_ns=np.arange(n, dtype=np.int64) * 10_000_000, t0_ns=0, q_rad=q, dq_radps=np.zeros_like(q),
               qcmd_rad=None, tau_nm=None, i_a=None, v_pack_v=None, head_p_m=np.tile([1.0, 2.0, 0.05], (n, 1)),
               head_quat_xyzw=quat, com_m=np.zeros((n, 3)), link_p_m=np.zeros((n, n_links, 3)), pose_source="test",
               com_source="test", mass_kg=7.2)


def test_a_straight_snake_lies_along_its_heading_behind_the_head() -> None:
    L, r = COBRA.module_length_m, COBRA.radius_m
    poses = capsule_poses(_run(np.zeros((2, COBRA.n_joints)), yaw_rad=np.pi / 2))  # heading +y
    # link i's centre is i module lengths behind the head's, along -y
    want = np.array([[1.0, 2.0 - i * L, 0.05] for i in range(COBRA.n_modules)])
    np.testing.assert_allclose(poses.centre_m[1], want, atol=1e-12)
    axis = matrix_from_quat_xyzw(poses.quat_xyzw)[..., :, 2]  # each capsule's own +z: the body axis
    np.testing.assert_allclose(axis[1], np.tile([0.0, 1.0, 0.0], (COBRA.n_modules, 1)), atol=1e-12)
    np.testing.assert_allclose(poses.start_m[1], want - axis[1] * (L / 2 - r), atol=1e-12)
    np.testing.assert_allclose(points_under(poses.centre_m, r)[1, :, 2], 0.05 - r)


def test_a_pitch_joint_tilts_the_links_behind_it() -> None:
    q = np.zeros((2, COBRA.n_joints))
    q[:, 0] = np.radians(30.0)  # joint_01 pitches (about +y): the links behind it tilt by 30 deg, the head stays
    c = capsule_poses(_run(q)).centre_m[1]
    assert c[0, 2] == pytest.approx(0.05)
    assert abs(c[1, 2] - 0.05) == pytest.approx(COBRA.module_length_m / 2 * np.sin(np.radians(30.0)), rel=1e-9)
    slope = np.abs(np.diff(c[1:, 2]) / np.diff(c[1:, 0]))
    np.testing.assert_allclose(slope, np.tan(np.radians(30.0)), rtol=1e-9)


def test_a_run_of_another_robot_is_refused() -> None:
    with pytest.raises(ReportError, match="13 links and 12 joints"):
        capsule_poses(_run(np.zeros((2, 12)), n_links=13))


def test_image_frames_keep_the_first_of_each_slot_inside_the_run() -> None:
    t = np.arange(150, dtype=np.int64) * 66_666_667  # 15 Hz for 10 s
    kept = image_frames(t, 2.0, int(t[0]) + 1_000_000_000, int(t[-1]))
    assert kept.size == 18  # 9 s of 2 Hz slots
    assert np.all(np.diff(t[kept]) >= 400_000_000) and np.all(np.diff(t[kept]) <= 600_000_000)
    assert t[kept[0]] >= 1_000_000_000
    assert image_frames(t, 0.0, int(t[0]), int(t[-1])).size == 0


def test_nearest_rows() -> None:
    t = np.array([0, 10, 20, 30], dtype=np.int64)
    np.testing.assert_array_equal(nearest_rows(t, np.array([-5, 4, 6, 15, 29, 99], dtype=np.int64)),
                                  [0, 0, 1, 1, 3, 3])


def test_a_path_in_its_own_frame_is_aligned_to_the_reference_start() -> None:
    from cobra_twin.viewer.body import aligned_at_start

    t = np.linspace(0.0, 1.0, 5)
    ref_p = np.column_stack([1.0 + t, 2.0 + 0 * t, 0.04 + 0 * t])  # heading +x from (1, 2)
    ref_q = np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))
    own_p = np.column_stack([0 * t, -t, 0 * t])  # the same motion seen in a frame turned by -90 deg
    own_q = np.tile([0.0, 0.0, -np.sin(np.pi / 4), np.cos(np.pi / 4)], (5, 1))
    np.testing.assert_allclose(aligned_at_start(own_p, own_q, ref_p, ref_q), ref_p, atol=1e-12)
