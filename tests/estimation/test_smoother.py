"""RTS smoothing of the ESKF output (cobra_twin.estimation.smoother) on a known trajectory."""

from __future__ import annotations

import numpy as np

from cobra_twin.estimation import so3
from cobra_twin.estimation.eskf import EskfConfig, ImuArrays, run_eskf
from cobra_twin.estimation.measurements import AbsolutePose, RelativePose

from .simulate import simulate


def _both(tr, ms, **kw):
    imu = ImuArrays(tr.t_s, tr.accel, tr.gyro)
    out = []
    for smooth in (False, True):
        cfg = EskfConfig(static_init_s=0.0, gate_probability=1.0, smooth=smooth, **kw)
        out.append(run_eskf(imu, ms, cfg, R0=tr.R[0], p0=tr.p[0], v0=tr.v[0]))
    return out


def _att_err_rad(res, tr) -> np.ndarray:
    R = np.array([so3.quat_to_matrix(q) for q in res.quat_xyzw])
    return np.linalg.norm([so3.log(a.T @ b) for a, b in zip(R, tr.R, strict=True)], axis=1)


def test_smoothed_track_is_closer_to_the_truth_between_sparse_absolute_poses() -> None:
    """Absolute poses at 2 Hz: between them the filter dead-reckons; the smoother uses the next one too.
    The last state has nothing after it: there the two agree."""
    for seed in (0, 1):
        tr = simulate(seed, duration_s=6.0)
        rng = np.random.default_rng(seed)
        sp, sth = 0.01, 0.005
        ms = [AbsolutePose(tr.t_s[i], tr.p[i] + rng.normal(0, sp, 3), so3.matrix_to_quat(tr.R[i]),
                           np.diag([sp**2] * 3 + [sth**2] * 3)) for i in range(100, len(tr.t_s), 100)]
        filt, smooth = _both(tr, ms)
        e_f = np.linalg.norm(filt.p_m - tr.p, axis=1)
        e_s = np.linalg.norm(smooth.p_m - tr.p, axis=1)
        rms_f, rms_s = np.sqrt(np.mean(e_f**2)), np.sqrt(np.mean(e_s**2))
        assert rms_s < 0.8 * rms_f, (seed, rms_s, rms_f)
        assert np.sqrt(np.mean(_att_err_rad(smooth, tr) ** 2)) < np.sqrt(np.mean(_att_err_rad(filt, tr) ** 2))
        np.testing.assert_allclose(smooth.p_m[-1], filt.p_m[-1], atol=1e-12)
        # velocity too, and nothing else of the output changes: the updates are the filter's
        assert np.sqrt(np.mean(np.sum((smooth.v_mps - tr.v) ** 2, axis=1))) < np.sqrt(
            np.mean(np.sum((filt.v_mps - tr.v) ** 2, axis=1)))
        assert filt.updates.equals(smooth.updates)


def test_pose_just_before_an_update_is_the_updated_pose() -> None:
    """A pose measured a few microseconds after an IMU sample (a camera stamp moved by its offset):
    the filter's state at the sample is the IMU prediction, the smoothed one the measured pose."""
    tr = simulate(4, duration_s=3.0)
    sp = 1e-4
    idx = np.arange(40, len(tr.t_s), 40)
    ms = [AbsolutePose(tr.t_s[i] + 2e-5, tr.p[i], so3.matrix_to_quat(tr.R[i]), np.diag([sp**2] * 3 + [1e-8] * 3))
          for i in idx]
    filt, smooth = _both(tr, ms)
    e_f = np.linalg.norm(filt.p_m[idx] - tr.p[idx], axis=1)
    e_s = np.linalg.norm(smooth.p_m[idx] - tr.p[idx], axis=1)
    assert np.median(e_s) < 3 * sp < np.median(e_f), (np.median(e_s), np.median(e_f))


def test_smoothing_through_relative_poses_and_their_clones() -> None:
    """VO-like relative poses at 15 Hz (stochastic cloning): the motion between frames, which the
    filter has only from the IMU, comes out closer to the truth smoothed. (Where the track is, the
    relative poses do not say: its drift is a random walk either way, and not compared.)"""
    tr = simulate(5, duration_s=5.0)
    rng = np.random.default_rng(7)
    idx = np.arange(0, len(tr.t_s), 13)
    sp, sth = 0.002, 0.001
    ms = []
    for i0, i1 in zip(idx[:-1], idx[1:], strict=True):
        dR = tr.R[i0].T @ tr.R[i1] @ so3.exp(rng.normal(0, sth, 3))
        dp = tr.R[i0].T @ (tr.p[i1] - tr.p[i0]) + rng.normal(0, sp, 3)
        ms.append(RelativePose(tr.t_s[i1], tr.t_s[i0], dp, dR, np.diag([sp**2] * 3 + [sth**2] * 3)))
    filt, smooth = _both(tr, ms)
    assert filt.updates["accepted"].all()
    mid = idx[:-1] + 6  # halfway between frames: the motion from the frame before
    def step_err(res):
        return np.linalg.norm((res.p_m[mid] - res.p_m[idx[:-1]]) - (tr.p[mid] - tr.p[idx[:-1]]), axis=1)
    rms_f, rms_s = np.sqrt(np.mean(step_err(filt) ** 2)), np.sqrt(np.mean(step_err(smooth) ** 2))
    assert rms_s < 0.85 * rms_f, (rms_s, rms_f)


def _random_F_blocks(rng, m: int):
    dt = np.full(m, 0.005)
    FA = rng.normal(0, 0.05, (m, 3, 3))
    FR = rng.normal(0, 0.005, (m, 3, 3))
    dRT = np.array([so3.exp(rng.normal(0, 0.01, 3)) for _ in range(m)])
    return dt, FA, FR, dRT


def _F(dt, FA, FR, dRT, n):
    F = np.eye(n)
    F[0:3, 3:6] = dt * np.eye(3)
    F[3:6, 6:9], F[3:6, 9:12], F[6:9, 6:9] = FA, FR, dRT
    F[6:9, 12:15] = -dt * np.eye(3)
    return F


def test_adjoint_sweep_is_the_batch_smoother() -> None:
    """On a linear-Gaussian chain with the filter's F structure, absolute updates, a clone and relative
    updates against it, the sweep's corrections are the batch (all-measurements) solution's."""
    from cobra_twin.estimation.smoother import SmootherTape

    rng = np.random.default_rng(3)
    K, n0 = 40, 15
    dt, FA, FR, dRT = _random_F_blocks(rng, K)
    Q = np.diag(rng.uniform(1e-6, 1e-4, n0))
    A = rng.normal(size=(n0, n0))
    P0 = A @ A.T * 1e-3 + np.eye(n0) * 1e-4
    sel = np.r_[0:3, 6:9]  # the pose rows a clone copies
    tape, m, P = SmootherTape(), np.zeros(n0), P0.copy()
    tape.record(0, P)
    filtered = [m[:9].copy()]
    factors = []  # (state index, H on it, clone state index or None, H on the clone's pose, z, R)
    clone_at = None
    for k in range(K):
        n = len(m)
        F = _F(dt[k], FA[k], FR[k], dRT[k], n)
        Qa = np.zeros((n, n))
        Qa[:n0, :n0] = Q
        m, P = F @ m, F @ P @ F.T + Qa
        tape.steps(dt[k : k + 1], FA[k : k + 1], FR[k : k + 1], dRT[k : k + 1], np.array([k + 1]), P[None])
        filtered.append(m[:9].copy())
        if k % 7 == 3 or (clone_at is not None and k % 5 == 0):
            H = rng.normal(size=(3, n))
            if clone_at is None:
                H[:, n0:] = 0.0
            R = np.eye(3) * 1e-3
            z = rng.normal(size=3) * 0.05
            y = z - H @ m
            S = H @ P @ H.T + R
            tape.update(y, H, S, P, np.zeros(n))
            G = P @ H.T @ np.linalg.inv(S)
            m, P = m + G @ y, (np.eye(n) - G @ H) @ P
            factors.append((k + 1, H[:, :n0], clone_at, H[:, n0:] if n > n0 else None, z, R))
        if k in (12, 24):  # clone the pose, replacing any clone
            tape.clone(len(m))
            J = np.zeros((n0 + 6, len(m)))
            J[:n0, :n0] = np.eye(n0)
            J[n0:, sel] = np.eye(6)
            m, P, clone_at = J @ m, J @ P @ J.T, k + 1
    corr = tape.corrections(K + 1, len(m))
    # batch: information form over x_0..x_K
    N = n0 * (K + 1)
    L, eta = np.zeros((N, N)), np.zeros(N)
    L[:n0, :n0] += np.linalg.inv(P0)
    Qi = np.linalg.inv(Q)
    for k in range(K):
        B = np.zeros((n0, N))
        B[:, n0 * (k + 1) : n0 * (k + 2)] = np.eye(n0)
        B[:, n0 * k : n0 * (k + 1)] = -_F(dt[k], FA[k], FR[k], dRT[k], n0)
        L += B.T @ Qi @ B
    for i, Hx, j, Hc, z, R in factors:
        B = np.zeros((3, N))
        B[:, n0 * i : n0 * (i + 1)] = Hx
        if j is not None and Hc is not None:
            B[:, n0 * j + sel] += Hc
        L += B.T @ np.linalg.solve(R, B)
        eta += B.T @ np.linalg.solve(R, z)
    smoothed = np.linalg.solve(L, eta).reshape(K + 1, n0)[:, :9]
    np.testing.assert_allclose(np.asarray(filtered) + corr, smoothed, atol=1e-7, rtol=1e-5)


def _windowed_problem():
    """A 4 s trajectory, its IMU, relative poses every 13 samples and absolute ones every 170."""
    tr = simulate(6, duration_s=4.0)
    rng = np.random.default_rng(11)
    idx = np.arange(0, len(tr.t_s), 13)
    sp, sth = 0.002, 0.001
    ms = [RelativePose(tr.t_s[i1] + 3e-6, tr.t_s[i0], tr.R[i0].T @ (tr.p[i1] - tr.p[i0]) + rng.normal(0, sp, 3),
                       tr.R[i0].T @ tr.R[i1] @ so3.exp(rng.normal(0, sth, 3)), np.diag([sp**2] * 3 + [sth**2] * 3))
          for i0, i1 in zip(idx[:-1], idx[1:], strict=True)]
    ms += [AbsolutePose(tr.t_s[i], tr.p[i], so3.matrix_to_quat(tr.R[i]), np.diag([1e-4] * 3 + [1e-5] * 3))
           for i in range(50, len(tr.t_s), 170)]
    return tr, ImuArrays(tr.t_s, tr.accel, tr.gyro), ms


def test_tape_spilled_in_small_windows_gives_the_same_bits(monkeypatch) -> None:
    """The tape written to its temporary file a few hundred bytes at a time (many windows, each
    read back newest first) smooths to exactly the states of the tape held in memory whole."""
    from cobra_twin.estimation import smoother

    tr, imu, ms = _windowed_problem()
    cfg = EskfConfig(static_init_s=0.0, gate_probability=1.0)
    spills: list[int] = []
    real_spill = smoother.SmootherTape._spill

    def counted(self):
        spills.append(len(self.ops))
        real_spill(self)

    monkeypatch.setattr(smoother.SmootherTape, "_spill", counted)
    monkeypatch.setattr(smoother, "TAPE_WINDOW_BYTES", 1 << 62)
    whole = run_eskf(imu, ms, cfg, R0=tr.R[0], p0=tr.p[0], v0=tr.v[0])
    assert not spills
    monkeypatch.setattr(smoother, "TAPE_WINDOW_BYTES", 600)
    windowed = run_eskf(imu, ms, cfg, R0=tr.R[0], p0=tr.p[0], v0=tr.v[0])
    assert len(spills) > 50
    for name in ("p_m", "v_mps", "quat_xyzw", "ba_mps2", "bg_radps", "sigma"):
        np.testing.assert_array_equal(getattr(windowed, name), getattr(whole, name), err_msg=name)
    unsmoothed = run_eskf(imu, ms, EskfConfig(static_init_s=0.0, gate_probability=1.0, smooth=False),
                          R0=tr.R[0], p0=tr.p[0], v0=tr.v[0])
    assert not np.array_equal(unsmoothed.p_m, whole.p_m)  # the windows carried a real sweep


def test_tape_without_a_temporary_file_stays_in_memory_and_gives_the_same_bits(monkeypatch) -> None:
    """Where no temporary file can be made, the spilled windows are held in memory (packed, by
    the spool) and the smoothed states are still those of the tape held whole."""
    import tempfile

    from cobra_twin import spool as spool_mod
    from cobra_twin.estimation import smoother

    tr, imu, ms = _windowed_problem()
    cfg = EskfConfig(static_init_s=0.0, gate_probability=1.0)
    monkeypatch.setattr(smoother, "TAPE_WINDOW_BYTES", 1 << 62)
    whole = run_eskf(imu, ms, cfg, R0=tr.R[0], p0=tr.p[0], v0=tr.v[0])
    made: list[bool] = []
    real_init = spool_mod.Spool.__init__

    def no_file(*args, **kw):
        raise OSError("no temporary file here")

    def counted(self, *args, **kw):
        real_init(self, *args, **kw)
        made.append(self.on_disk)

    monkeypatch.setattr(tempfile, "TemporaryFile", no_file)
    monkeypatch.setattr(spool_mod.Spool, "__init__", counted)
    monkeypatch.setattr(smoother, "TAPE_WINDOW_BYTES", 600)
    held = run_eskf(imu, ms, cfg, R0=tr.R[0], p0=tr.p[0], v0=tr.v[0])
    assert made and not any(made)  # the tape spilled, to memory
    for name in ("p_m", "v_mps", "quat_xyzw", "ba_mps2", "bg_radps", "sigma"):
        np.testing.assert_array_equal(getattr(held, name), getattr(whole, name), err_msg=name)
