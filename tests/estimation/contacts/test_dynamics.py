"""Floating-base dynamics against PyBullet's own mass matrix and inverse dynamics."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.estimation.contacts.dynamics import (
    ChainModel,
    chain_state,
    dynamics,
    point_jacobian,
    quat_xyzw_to_matrix,
)

from .chain_fixture import random_chain_urdf

N_LINKS = 5
PERM_PB = np.r_[3, 4, 5, 0, 1, 2, 6:6 + N_LINKS - 1]  # PyBullet floating base: [w, v], ours [v, w]


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    p.setGravity(0, 0, -GRAVITY_MPS2, physicsClientId=cid)
    yield cid
    p.disconnect(physicsClientId=cid)


def _random_state(seed: int):
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    return rng, quat, rng.normal(size=3), rng.uniform(-1.0, 1.0, N_LINKS - 1)


def test_fixed_base_matches_pybullet(tmp_path: Path, client: int) -> None:
    path = random_chain_urdf(tmp_path / "c.urdf", N_LINKS, seed=1)
    model = ChainModel.from_urdf(path, 0.05, 0.14)
    rng, quat, pos, q = _random_state(2)
    quat = np.array([0.0, 0.0, 0.0, 1.0])  # PyBullet's ID tree ignores a fixed base's orientation
    body = p.loadURDF(str(path), pos.tolist(), quat.tolist(), useFixedBase=True,
                      flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    dq, ddq = rng.normal(size=N_LINKS - 1), rng.normal(size=N_LINKS - 1)
    M_pb = np.array(p.calculateMassMatrix(body, q.tolist(), physicsClientId=client))
    tau_pb = np.array(p.calculateInverseDynamics(body, q.tolist(), dq.tolist(), ddq.tolist(),
                                                 physicsClientId=client))
    u = np.r_[np.zeros(6), dq]
    st = chain_state(model, quat_xyzw_to_matrix(quat)[None], pos[None], q[None], u[None])
    d = dynamics(model, st)
    np.testing.assert_allclose(d.M[0, 6:, 6:], M_pb, atol=1e-12)
    np.testing.assert_allclose((d.M[0] @ np.r_[np.zeros(6), ddq] + d.h[0])[6:], tau_pb, atol=1e-10)


def test_floating_mass_matrix_matches_pybullet(tmp_path: Path, client: int) -> None:
    path = random_chain_urdf(tmp_path / "c.urdf", N_LINKS, seed=3)
    model = ChainModel.from_urdf(path, 0.05, 0.14)
    _, quat, pos, q = _random_state(4)
    body = p.loadURDF(str(path), flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    p.resetBasePositionAndOrientation(body, pos.tolist(), quat.tolist(), physicsClientId=client)
    for k in range(N_LINKS - 1):
        p.resetJointState(body, k, q[k], physicsClientId=client)
    # PyBullet's floating-base tree takes the base twist in the base frame, angular first
    M_pb = np.array(p.calculateMassMatrix(body, q.tolist(), physicsClientId=client))
    R = quat_xyzw_to_matrix(quat)
    st = chain_state(model, R[None], pos[None], q[None])
    T = np.eye(model.n_dof)
    T[0:3, 0:3] = T[3:6, 3:6] = R
    M_ours_body = T.T @ dynamics(model, st).M[0][np.ix_(PERM_PB, PERM_PB)] @ T
    np.testing.assert_allclose(M_ours_body, M_pb, atol=1e-12)
    assert M_pb.shape == (6 + N_LINKS - 1,) * 2


def _float_map(xi: np.ndarray, body: int, cid: int) -> np.ndarray:
    """T (6, 6): our base twist [v, w] (world) per unit rate of the six dummy joints."""
    T = np.zeros((6, 6))
    for k in range(6):
        for j in range(6):
            p.resetJointState(body, j, xi[j], 1.0 if j == k else 0.0, physicsClientId=cid)
        ls = p.getLinkState(body, 5, computeLinkVelocity=1, physicsClientId=cid)
        T[:, k] = np.r_[ls[6], ls[7]]
    return T


def test_floating_inverse_dynamics_matches_pybullet(tmp_path: Path, client: int) -> None:
    """Six massless joints in front of the base make PyBullet's fixed-base ID exact for ours."""
    path = random_chain_urdf(tmp_path / "c.urdf", N_LINKS, seed=5, floating_as_fixed=True)
    model = ChainModel.from_urdf(random_chain_urdf(tmp_path / "m.urdf", N_LINKS, seed=5), 0.05, 0.14)
    rng = np.random.default_rng(6)
    body = p.loadURDF(str(path), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                      physicsClientId=client)
    nj = 6 + N_LINKS - 1
    xi, xid, xidd = rng.uniform(-1, 1, nj), rng.normal(size=nj), rng.normal(size=nj)
    tau_pb = np.array(p.calculateInverseDynamics(body, xi.tolist(), xid.tolist(), xidd.tolist(),
                                                 physicsClientId=client))
    eps = 1e-6
    T = _float_map(xi, body, client)
    T_dot = (_float_map(xi[:6] + eps * xid[:6], body, client)
             - _float_map(xi[:6] - eps * xid[:6], body, client)) / (2 * eps)
    for j in range(nj):
        p.resetJointState(body, j, xi[j], physicsClientId=client)
    ls = p.getLinkState(body, 5, computeForwardKinematics=1, physicsClientId=client)
    R, pos = quat_xyzw_to_matrix(np.array(ls[5])), np.array(ls[4])
    u = np.r_[T @ xid[:6], xid[6:]]
    u_dot = np.r_[T @ xidd[:6] + T_dot @ xid[:6], xidd[6:]]
    st = chain_state(model, R[None], pos[None], xi[None, 6:], u[None])
    d = dynamics(model, st)
    gen = d.M[0] @ u_dot + d.h[0]
    np.testing.assert_allclose(T.T @ gen[:6], tau_pb[:6], atol=1e-6)
    np.testing.assert_allclose(gen[6:], tau_pb[6:], atol=1e-6)


def test_momentum_terms_are_consistent(tmp_path: Path) -> None:
    """p = M u, and d/dt(M) u - C u equals the C^T u the observer uses (Mdot = C + C^T)."""
    model = ChainModel.from_urdf(random_chain_urdf(tmp_path / "c.urdf", N_LINKS, seed=7), 0.05, 0.14)
    rng, quat, pos, q = _random_state(8)
    u = rng.normal(size=model.n_dof)
    R = quat_xyzw_to_matrix(quat)
    st = chain_state(model, R[None], pos[None], q[None], u[None])
    d = dynamics(model, st)
    eps = 1e-6

    def m_at(s: float) -> np.ndarray:
        w = u[3:6] * s
        ang = np.linalg.norm(w)
        k = w / ang if ang > 0 else np.zeros(3)
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        dR = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K
        s_ = chain_state(model, (dR @ R)[None], (pos + s * u[:3])[None], (q + s * u[6:])[None])
        return dynamics(model, s_).M[0]

    M_dot = (m_at(eps) - m_at(-eps)) / (2 * eps)
    c_u = d.h[0] - d.g[0]
    np.testing.assert_allclose(M_dot @ u - c_u, d.coriolis_T_u[0], atol=1e-6)
    np.testing.assert_allclose(d.p[0], d.M[0] @ u)


def test_point_jacobian_matches_finite_difference(tmp_path: Path) -> None:
    model = ChainModel.from_urdf(random_chain_urdf(tmp_path / "c.urdf", N_LINKS, seed=9), 0.05, 0.14)
    rng, quat, pos, q = _random_state(10)
    R = quat_xyzw_to_matrix(quat)
    st = chain_state(model, R[None], pos[None], q[None])
    Jv, _, _, _ = point_jacobian(model, st, 3, st.com_world[:, 3])
    dq = rng.normal(size=N_LINKS - 1) * 1e-6
    st2 = chain_state(model, R[None], pos[None], (q + dq)[None])
    np.testing.assert_allclose(st2.com_world[0, 3] - st.com_world[0, 3], Jv[0, :, 6:] @ dq, atol=1e-10)


def test_cobra_model_from_twin_urdf_matches_pybullet(tmp_path: Path, client: int) -> None:
    from cobra_twin.model.spec import COBRA
    from cobra_twin.model.urdf import write_urdf

    model = ChainModel.from_spec(COBRA)
    assert model.n_dof == 17
    assert model.total_mass_kg == pytest.approx(COBRA.total_mass_kg)
    body = p.loadURDF(str(write_urdf(COBRA, tmp_path / "cobra.urdf")),
                      flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    q = np.random.default_rng(11).uniform(-1.0, 1.0, 11)
    for k in range(11):
        p.resetJointState(body, k, q[k], physicsClientId=client)
    M_pb = np.array(p.calculateMassMatrix(body, q.tolist(), physicsClientId=client))
    st = chain_state(model, np.eye(3)[None], np.zeros((1, 3)), q[None])
    perm = np.r_[3, 4, 5, 0, 1, 2, 6:17]
    np.testing.assert_allclose(dynamics(model, st).M[0][np.ix_(perm, perm)], M_pb, atol=1e-12)


def test_dynamics_in_blocks_equals_all_at_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The terms computed a block of instants at a time are the same, bit for bit, as at once."""
    import cobra_twin.estimation.contacts.dynamics as dyn

    model = ChainModel.from_urdf(random_chain_urdf(tmp_path / "c.urdf", N_LINKS, seed=5), 0.05, 0.14)
    rng = np.random.default_rng(6)
    n = 23
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    st = chain_state(model, quat_xyzw_to_matrix(quat), rng.normal(size=(n, 3)),
                     rng.uniform(-1.0, 1.0, (n, N_LINKS - 1)), rng.normal(size=(n, 6 + N_LINKS - 1)))
    whole = dynamics(model, st)
    monkeypatch.setattr(dyn, "DYNAMICS_BLOCK", 5)  # 23 instants: four whole blocks and a part
    blocks = dynamics(model, st)
    for f in fields(dyn.Dynamics):
        assert np.array_equal(getattr(blocks, f.name), getattr(whole, f.name)), f.name


def test_cross3_is_numpys_cross_bit_for_bit() -> None:
    """The package's cross product gives np.cross's bits, broadcasting as it does."""
    from cobra_twin.estimation.contacts.dynamics import cross3

    rng = np.random.default_rng(9)
    for sa, sb in (((40, 3), (40, 3)), ((7, 5, 1, 3), (4, 3)), ((1, 1, 3), (6, 2, 4, 3))):
        a, b = rng.normal(size=sa), rng.normal(size=sb)
        assert np.array_equal(cross3(a, b), np.cross(a, b))
        assert np.array_equal(cross3(a[..., ::-1], b), np.cross(a[..., ::-1], b))  # strided input
