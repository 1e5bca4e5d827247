"""Floating-base rigid-body dynamics of COBRA's serial chain, vectorised over time.

Generalised velocity ``u = [v_base (3, world, of the base frame origin), w_base (3, world),
dq (n_joints)]``, so ``u`` has ``6 + n_joints`` entries (17 for COBRA). Everything is built
from per-link Jacobians of the centre of mass (the composite / Jacobian-transpose form of
Newton-Euler): ``M = sum J_i^T A_i J_i``, ``h = sum J_i^T (A_i Jdot_i u + [0, w x I w]) - g``.
The same Jacobians give the contact Jacobians at candidate points along each link.
"""

from __future__ import annotations

import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError

#: Gravity as a world vector (z up), m/s^2: standard gravity from the contract.
G_WORLD_MPS2 = np.array([0.0, 0.0, -GRAVITY_MPS2])

FloatArray = NDArray[np.float64]


def _skew(v: FloatArray) -> FloatArray:
    """(..., 3) -> (..., 3, 3) cross-product matrices."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a x b`` over the last axis (length 3, the others broadcast): the products and
    differences ``np.cross`` takes, in its order (so the same bits), without its axis handling,
    which costs more than the arithmetic on the small per-block arrays of this package."""
    shape = np.broadcast_shapes(a.shape, b.shape)
    out = np.empty(shape)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def _rpy_matrix(rpy: FloatArray) -> FloatArray:
    """URDF fixed-axis roll-pitch-yaw -> rotation matrix (3, 3): R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _axis_angle(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Rodrigues: unit axis (3,), angles (N,) -> (N, 3, 3)."""
    k = _skew(axis)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def quat_xyzw_to_matrix(quat_xyzw: FloatArray) -> FloatArray:
    """Unit quaternions (..., 4) in x, y, z, w order -> rotation matrices (..., 3, 3)."""
    q = np.asarray(quat_xyzw, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - z * w)
    out[..., 0, 2] = 2 * (x * z + y * w)
    out[..., 1, 0] = 2 * (x * y + z * w)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - x * w)
    out[..., 2, 0] = 2 * (x * z - y * w)
    out[..., 2, 1] = 2 * (y * z + x * w)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


@dataclass(frozen=True)
class ChainModel:
    """A serial chain of rigid links, link 0 the floating base, joint k moving link k+1.

    Attributes
    ----------
    link_names : names, base first.
    T_parent_joint : (n_links, 4, 4) joint (= child link) frame in the parent link frame at
        zero joint angle; entry 0 is the identity.
    axis_link : (n_links, 3) unit joint axis in the child link frame (entry 0 unused).
    mass_kg : (n_links,).
    com_link_m : (n_links, 3) centre of mass in the link frame.
    inertia_com_link_kgm2 : (n_links, 3, 3) inertia about the centre of mass, link axes.
    body_axis_link : unit vector along the body in each link frame (link x).
    radius_m, module_length_m : shell radius and link length, for candidate contact points.
    shell_profile_yz : (K, 2) cross-section of the shell in the link's (y, z) plane, m, or
        None for a round shell of ``radius_m`` (the twin's shell has a flat underside).
    """

    link_names: tuple[str, ...]
    T_parent_joint: FloatArray
    axis_link: FloatArray
    mass_kg: FloatArray
    com_link_m: FloatArray
    inertia_com_link_kgm2: FloatArray
    radius_m: float
    module_length_m: float
    body_axis_link: tuple[float, float, float] = (1.0, 0.0, 0.0)
    shell_profile_yz: FloatArray | None = None

    @property
    def n_links(self) -> int:
        return len(self.link_names)

    @property
    def n_joints(self) -> int:
        return self.n_links - 1

    @property
    def n_dof(self) -> int:
        return 6 + self.n_joints

    @property
    def total_mass_kg(self) -> float:
        return float(self.mass_kg.sum())

    @classmethod
    def from_urdf(cls, path: str | Path, radius_m: float, module_length_m: float) -> ChainModel:
        """Parse a serial-chain URDF (revolute joints, one child per link) into a model.

        Raises
        ------
        ContactError
            If the file is unreadable or the chain is not a simple serial chain.
        """
        try:
            root = ET.parse(str(path)).getroot()
        except (OSError, ET.ParseError) as err:
            raise ContactError(f"cannot read URDF {path}: {err}") from err
        links = {el.get("name"): el for el in root.findall("link")}
        joints = [j for j in root.findall("joint") if j.get("type") in ("revolute", "continuous")]
        by_parent = {j.find("parent").get("link"): j for j in joints}  # type: ignore[union-attr]
        children = {j.find("child").get("link") for j in joints}  # type: ignore[union-attr]
        roots = [n for n in links if n not in children and n in by_parent]
        if len(roots) != 1 or len(by_parent) != len(joints):
            raise ContactError(f"URDF {path} is not a serial chain of revolute joints; "
                               "the contact model needs head -> tail with one child per link")
        names, T_pj, axes = [roots[0]], [np.eye(4)], [np.zeros(3)]
        while names[-1] in by_parent:
            j = by_parent[names[-1]]
            origin = j.find("origin")
            xyz = _floats(origin, "xyz") if origin is not None else np.zeros(3)
            rpy = _floats(origin, "rpy") if origin is not None else np.zeros(3)
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = _rpy_matrix(rpy), xyz
            axis_el = j.find("axis")
            axis = _floats(axis_el, "xyz") if axis_el is not None else np.array([1.0, 0, 0])
            names.append(j.find("child").get("link"))  # type: ignore[union-attr]
            T_pj.append(T)
            axes.append(axis / np.linalg.norm(axis))
        masses, coms, inertias = [], [], []
        for n in names:
            m, c, inertia = _inertial(links[n])
            masses.append(m)
            coms.append(c)
            inertias.append(inertia)
        return cls(
            link_names=tuple(str(n) for n in names),
            T_parent_joint=np.array(T_pj),
            axis_link=np.array(axes),
            mass_kg=np.array(masses),
            com_link_m=np.array(coms),
            inertia_com_link_kgm2=np.array(inertias),
            radius_m=float(radius_m),
            module_length_m=float(module_length_m),
        )

    @classmethod
    def from_spec(cls, spec: object) -> ChainModel:
        """The model of the twin's own URDF for ``spec`` (a ``CobraSpec``)."""
        from dataclasses import replace

        from cobra_twin.model.urdf import shell_profile_yz, write_urdf

        with tempfile.TemporaryDirectory(prefix="cobra_contacts_") as tmp:
            path = write_urdf(spec, Path(tmp) / "cobra.urdf")  # type: ignore[arg-type]
            model = cls.from_urdf(path, spec.radius_m, spec.module_length_m)  # type: ignore[attr-defined]
        return replace(model, shell_profile_yz=shell_profile_yz(spec))  # type: ignore[arg-type]


def _floats(el: ET.Element, key: str) -> FloatArray:
    return np.array([float(v) for v in (el.get(key) or "0 0 0").split()])


def _inertial(link: ET.Element) -> tuple[float, FloatArray, FloatArray]:
    inertial = link.find("inertial")
    if inertial is None:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    m = float(inertial.find("mass").get("value"))  # type: ignore[union-attr,arg-type]
    origin = inertial.find("origin")
    xyz = _floats(origin, "xyz") if origin is not None else np.zeros(3)
    rpy = _floats(origin, "rpy") if origin is not None else np.zeros(3)
    el = inertial.find("inertia")
    g = {k: float(el.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}  # type: ignore[union-attr]
    i_in = np.array(
        [[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]], [g["ixz"], g["iyz"], g["izz"]]]
    )
    R = _rpy_matrix(rpy)
    return m, xyz, R @ i_in @ R.T


@dataclass(frozen=True)
class ChainState:
    """Kinematics of the chain at N instants (all world frame).

    Attributes
    ----------
    R_world_link : (N, L, 3, 3); p_world_link : (N, L, 3) link frame origins (joint k's
        origin is that of link k+1); z_world_joint : (N, L, 3) joint axes (row 0 zero).
    com_world : (N, L, 3); w_world_link : (N, L, 3) angular velocity;
    v_world_link : (N, L, 3) velocity of the link frame origin; u : (N, 6+J) the generalised
        velocity the state was built with.
    """

    R_world_link: FloatArray
    p_world_link: FloatArray
    z_world_joint: FloatArray
    com_world: FloatArray
    w_world_link: FloatArray
    v_world_link: FloatArray
    u: FloatArray


def chain_state(
    model: ChainModel, R_world_base: FloatArray, p_world_base: FloatArray, q_rad: FloatArray,
    u: FloatArray | None = None,
) -> ChainState:
    """Forward kinematics and velocities.

    Parameters
    ----------
    R_world_base : (N, 3, 3); p_world_base : (N, 3) base link frame pose.
    q_rad : (N, J) joint angles.
    u : (N, 6+J) generalised velocity, or None for zero.
    """
    R_b = np.asarray(R_world_base, float)
    n = R_b.shape[0]
    q = np.asarray(q_rad, float).reshape(n, model.n_joints)
    u = np.zeros((n, model.n_dof)) if u is None else np.asarray(u, float).reshape(n, model.n_dof)
    L = model.n_links
    R = np.empty((n, L, 3, 3))
    p = np.empty((n, L, 3))
    z = np.zeros((n, L, 3))
    w = np.empty((n, L, 3))
    v = np.empty((n, L, 3))
    R[:, 0], p[:, 0] = R_b, np.asarray(p_world_base, float).reshape(n, 3)
    w[:, 0], v[:, 0] = u[:, 3:6], u[:, 0:3]
    for k in range(1, L):
        T = model.T_parent_joint[k]
        R_joint = R[:, k - 1] @ T[:3, :3]
        p[:, k] = p[:, k - 1] + R[:, k - 1] @ T[:3, 3]
        z[:, k] = R_joint @ model.axis_link[k]
        R[:, k] = R_joint @ _axis_angle(model.axis_link[k], q[:, k - 1])
        dq = u[:, 5 + k]
        v[:, k] = v[:, k - 1] + cross3(w[:, k - 1], p[:, k] - p[:, k - 1])
        w[:, k] = w[:, k - 1] + z[:, k] * dq[:, None]
    com = p + np.einsum("nlij,lj->nli", R, model.com_link_m)
    return ChainState(R, p, z, com, w, v, u)


def _point_velocity(st: ChainState, link: int, x: FloatArray) -> FloatArray:
    """Velocity (N, 3) of world points x (N, 3) fixed to ``link``."""
    return st.v_world_link[:, link] + np.cross(st.w_world_link[:, link], x - st.p_world_link[:, link])


def point_jacobian(
    model: ChainModel, st: ChainState, link: int, x_world: FloatArray, with_dot: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
    """Linear and angular Jacobians of points fixed to ``link``.

    Parameters
    ----------
    x_world : (N, 3) world positions of the points.
    with_dot : also return the time derivatives (needs ``st.u``).

    Returns
    -------
    Jv, Jw : (N, 3, 6+J) with ``v_point = Jv u`` and ``w_link = Jw u``.
    Jv_dot, Jw_dot : (N, 3, 6+J) or None.
    """
    n = x_world.shape[0]
    nd = model.n_dof
    Jv, Jw = np.zeros((n, 3, nd)), np.zeros((n, 3, nd))
    Jv[:, :, 0:3] = np.eye(3)
    r_b = x_world - st.p_world_link[:, 0]
    Jv[:, :, 3:6] = -_skew(r_b)
    Jw[:, :, 3:6] = np.eye(3)
    for k in range(1, link + 1):
        Jv[:, :, 5 + k] = np.cross(st.z_world_joint[:, k], x_world - st.p_world_link[:, k])
        Jw[:, :, 5 + k] = st.z_world_joint[:, k]
    if not with_dot:
        return Jv, Jw, None, None
    Jv_d, Jw_d = np.zeros_like(Jv), np.zeros_like(Jw)
    xdot = _point_velocity(st, link, x_world)
    Jv_d[:, :, 3:6] = -_skew(xdot - st.v_world_link[:, 0])
    for k in range(1, link + 1):
        zdot = np.cross(st.w_world_link[:, k], st.z_world_joint[:, k])
        Jv_d[:, :, 5 + k] = np.cross(zdot, x_world - st.p_world_link[:, k]) + np.cross(
            st.z_world_joint[:, k], xdot - st.v_world_link[:, k]
        )
        Jw_d[:, :, 5 + k] = zdot
    return Jv, Jw, Jv_d, Jw_d


@dataclass(frozen=True)
class Dynamics:
    """Rigid-body terms at N instants, ``M u_dot + h = S^T tau + sum J_c^T f``.

    Attributes
    ----------
    M : (N, D, D) mass matrix; h : (N, D) Coriolis, centrifugal and gravity;
    g : (N, D) gravity alone; p : (N, D) generalised momentum ``M u``;
    coriolis_T_u : (N, D) ``C^T u`` (with ``Mdot = C + C^T``), for the momentum observer.
    """

    M: FloatArray
    h: FloatArray
    g: FloatArray
    p: FloatArray
    coriolis_T_u: FloatArray


#: Instants the rigid-body terms are computed over at a time: the links' stacked Jacobians
#: (N, L, 3, D) and the (N, 6 L, D) factor of the mass matrix are temporaries a block long, not
#: the trial's length (every instant's terms are the same); a block this size stays in cache.
#: (256, with ``isolate.CHUNK_SAMPLES`` alike, puts the contacts stage's peak 12-19 MB lower on
#: the 20-120 s throughput trials but costs it about 10 % more CPU: more numpy calls per sample.)
DYNAMICS_BLOCK = 512


def dynamics(model: ChainModel, st: ChainState, gravity_mps2: FloatArray = G_WORLD_MPS2) -> Dynamics:
    """Mass matrix, bias forces and momentum terms for a chain state (see :class:`Dynamics`),
    :data:`DYNAMICS_BLOCK` instants at a time."""
    n = st.u.shape[0]
    if n <= DYNAMICS_BLOCK:
        return _dynamics(model, st, gravity_mps2)
    parts = [_dynamics(model, ChainState(**{f.name: np.asarray(getattr(st, f.name))[a:a + DYNAMICS_BLOCK]
                                            for f in fields(ChainState)}), gravity_mps2)
             for a in range(0, n, DYNAMICS_BLOCK)]
    return Dynamics(**{f.name: np.concatenate([getattr(d, f.name) for d in parts]) for f in fields(Dynamics)})


class _LinkMotion(NamedTuple):
    """Kinematic terms of every link's centre of mass, all links at once.

    Attributes
    ----------
    Jv : (N, L, 3, 6+J) linear Jacobians of the centres of mass.
    xdot : (N, L, 3) their velocities.
    zdot : (N, J, 3) time derivatives of the joint axes.
    dv_joint : (N, L, 3, J) the joint columns of ``d/dt Jv``: ``zdot_k x (x_l - p_k) + z_k x
        (xdot_l - v_k)`` for the links ``l`` joint ``k`` moves, 0 elsewhere (the base's
        rotation columns of ``d/dt Jv`` are ``-skew(xdot_l - v_0)``, its translation ones 0).
    moved : (1, L, 1, J) 1 where joint k moves link l.
    """

    Jv: FloatArray
    xdot: FloatArray
    zdot: FloatArray
    dv_joint: FloatArray
    moved: FloatArray


def _link_motion(model: ChainModel, st: ChainState) -> _LinkMotion:
    """:class:`_LinkMotion` of a chain state (``point_jacobian(..., with_dot=True)`` of each
    link's ``com_world``, without forming the angular Jacobians and the derivatives' zeros)."""
    n, L = st.com_world.shape[:2]
    x, p, z, w, v = st.com_world, st.p_world_link, st.z_world_joint, st.w_world_link, st.v_world_link
    xdot = v + cross3(w, x - p)  # velocity of each link's centre of mass
    moved = (np.arange(L)[:, None] >= np.arange(1, L)[None, :])[None, :, None, :].astype(float)
    zk, zdot = z[:, 1:], cross3(w, z)[:, 1:]  # (N, J, 3)
    # Jv's joint columns z_k x (x_l - p_k), and d/dt Jv's zdot_k x (x_l - p_k) + z_k x (xdot_l - v_k),
    # for every k and l as one (3 J, 3 or 6) x (3 or 6, L) product per instant
    J = L - 1
    jv = np.matmul(_skew(zk).reshape(n, 3 * J, 3), np.swapaxes(x, 1, 2)).reshape(n, J, 3, L)
    jv -= cross3(zk, p[:, 1:])[..., None]
    rot = np.concatenate([_skew(zdot), _skew(zk)], axis=3).reshape(n, 3 * J, 6)
    at = np.concatenate([x, xdot], axis=2).transpose(0, 2, 1)  # (N, 6, L)
    dv = np.matmul(rot, at).reshape(n, J, 3, L) - (cross3(zdot, p[:, 1:]) + cross3(zk, v[:, 1:]))[..., None]
    Jv = np.empty((n, L, 3, 6 + J))
    Jv[..., 0:3] = np.eye(3)
    Jv[..., 3:6] = -_skew(x - p[:, None, 0])
    np.multiply(jv.transpose(0, 3, 2, 1), moved, out=Jv[..., 6:])
    return _LinkMotion(Jv, xdot, zdot, dv.transpose(0, 3, 2, 1) * moved, moved)


def _inertia_sqrt(model: ChainModel) -> FloatArray:
    """Symmetric square roots (L, 3, 3) of the links' inertias about their centres of mass."""
    lam, V = np.linalg.eigh(model.inertia_com_link_kgm2)
    root: FloatArray = np.einsum("lij,lj,lkj->lik", V, np.sqrt(np.maximum(lam, 0.0)), V)
    return root


def _transpose_sum(J: FloatArray, f: FloatArray) -> FloatArray:
    """``sum_l J_l' f_l`` (N, C) of per-link matrices ``J`` (N, L, 3, C) and vectors ``f``
    (N, L, 3) (or broadcastable to it), as one product per instant."""
    n, L, _, nd = J.shape
    f = np.broadcast_to(f, (n, L, 3)).reshape(n, 1, 3 * L)
    out: FloatArray = np.matmul(f, J.reshape(n, 3 * L, nd))[:, 0]
    return out


def _angular_transpose_sum(z: FloatArray, f: FloatArray) -> FloatArray:
    """``sum_l Jw_l' f_l`` (N, 6+J) for vectors ``f`` (N, L, 3), with ``Jw_l = [0, I, z_1 .. z_l,
    0 ..]``: the sum of ``f`` on the base's rotation rows, ``z_k . sum_{l >= k} f_l`` on joint
    ``k``'s. With ``z`` the axes' derivatives (and the rotation rows 0) it is ``Jw_dot``'s."""
    n, L, _ = f.shape
    tail = np.cumsum(f[:, ::-1], axis=1)[:, ::-1]  # sum over the links from l on
    out = np.zeros((n, 6 + L - 1))
    out[:, 3:6] = tail[:, 0]
    out[:, 6:] = np.einsum("nki,nki->nk", z, tail[:, 1:])
    return out


def _dynamics(model: ChainModel, st: ChainState, gravity_mps2: FloatArray) -> Dynamics:
    """:func:`dynamics` of one block of instants, all links at once: the mass matrix as
    ``B'B`` with ``B`` the links' ``sqrt(m) Jv`` and ``sqrt(I) R' Jw`` stacked (one product of
    (N, 6 L, 6+J) blocks); the angular Jacobians and the Jacobians' derivatives enter through
    their structure (``Jw u = w``, ``Jw_dot u = sum_{k <= l} zdot_k dq_k``, suffix sums for the
    transposed products), never as (N, L, 3, 6+J) arrays."""
    n, nd = st.u.shape
    u, w, R, z = st.u, st.w_world_link, st.R_world_link, st.z_world_joint[:, 1:]
    v0, w0, dq = u[:, 0:3], u[:, 3:6], u[:, 6:]
    m = model.mass_kg[None, :, None]
    lm = _link_motion(model, st)
    Rt = np.swapaxes(R, 2, 3)
    L = R.shape[1]
    SRt = _inertia_sqrt(model)[None] @ Rt  # sqrt(I) R', (n, L, 3, 3)
    rows = np.empty((n, L, 6, nd))  # each link's sqrt(m) Jv over sqrt(I) R' Jw
    np.multiply(np.sqrt(m)[..., None], lm.Jv, out=rows[:, :, :3])
    rows[:, :, 3:, 0:3] = 0.0
    rows[:, :, 3:, 3:6] = SRt
    srz = np.matmul(SRt.reshape(n, 3 * L, 3), np.swapaxes(z, 1, 2)).reshape(n, L, 3, nd - 6)  # sqrt(I) R' z_k
    np.multiply(srz, lm.moved, out=rows[:, :, 3:, 6:])
    B = rows.reshape(n, 6 * L, nd)
    M = np.matmul(B.transpose(0, 2, 1), B)
    I_w = R @ model.inertia_com_link_kgm2[None] @ Rt
    rel = lm.xdot - v0[:, None]  # centre-of-mass velocity relative to the base origin's
    a_bias = cross3(w0[:, None], rel) + np.matmul(lm.dv_joint, dq[:, None, :, None])[..., 0]  # Jv_dot u
    al_bias = np.zeros_like(w)
    al_bias[:, 1:] = np.cumsum(lm.zdot * dq[..., None], axis=1)  # Jw_dot u
    Iw = np.matmul(I_w, w[..., None])[..., 0]
    torque = np.matmul(I_w, al_bias[..., None])[..., 0] + cross3(w, Iw)
    g = -_transpose_sum(lm.Jv, m * gravity_mps2)
    h = _transpose_sum(lm.Jv, m * a_bias) + _angular_transpose_sum(z, torque) + g
    f = m * lm.xdot  # momentum of each link's centre of mass (Jv u = xdot)
    ctu = _angular_transpose_sum(lm.zdot, Iw)
    ctu[:, 3:6] = cross3(rel, f).sum(axis=1)  # Jv_dot's rotation rows: skew(rel)' = -skew(rel)
    ctu[:, 6:] += _transpose_sum(lm.dv_joint, f)
    p = np.matmul(M, u[:, :, None])[:, :, 0]
    return Dynamics(M=M, h=h, g=g, p=p, coriolis_T_u=ctu)
