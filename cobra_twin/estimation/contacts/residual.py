"""Joint-space (17-dof) external-force residuals: momentum observer and inverse dynamics.

Both estimate ``tau_ext = sum_i J_i^T f_i`` from measured joint torques and the measured
motion, with no contact in the model (``M u_dot + h = S^T tau + tau_ext``):

- the generalised-momentum observer (De Luca and Mattone 2005; Haddadin, De Luca and
  Albu-Schaeffer, T-RO 2017): ``r = K (p - p0 - int(S^T tau + C^T u - g + r))``, which
  needs velocities but never their derivatives;
- the direct inverse-dynamics residual ``M u_dot + h - S^T tau``, with ``u_dot`` from a
  central difference of the measured velocities (or the IMU acceleration for the base);
- for comparison, the quasi-static residual ``g(q) - S^T tau`` (no inertial terms at all).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.dynamics import (
    DYNAMICS_BLOCK,
    ChainModel,
    ChainState,
    Dynamics,
    chain_state,
    dynamics,
)

FloatArray = NDArray[np.float64]

DEFAULT_OBSERVER_GAIN_PER_S = 60.0

#: samples whose chain state and rigid-body terms (the (n, 6+J, 6+J) mass matrices, the links'
#: (n, L, 3, 3) attitudes ...) exist at a time: the residuals and the force fit compute them
#: block by block and keep only per-sample vectors, so memory stays flat in the trial's length
#: (every sample's terms are its own: the block size changes no bit of any result). The rigid-body
#: terms' own block, so that :func:`dynamics` takes each block whole.
TERMS_BLOCK = DYNAMICS_BLOCK


@dataclass(frozen=True)
class MotionInput:
    """What the detector is given: measured joints and head motion, nothing from truth.

    Attributes
    ----------
    t_s : (N,) s since trial start, strictly increasing.
    q_rad, dq_radps, tau_nm : (N, J) joint angle, rate and torque (from current).
    R_world_head : (N, 3, 3) head attitude (world z up).
    w_world_radps : (N, 3) head angular velocity, world frame.
    v_world_mps : (N, 3) head-origin velocity, world frame (from the IMU/estimator; a
        constant offset does not change any residual, the dynamics being Galilean-invariant).
    a_world_mps2 : (N, 3) head-origin acceleration, world frame (gravity removed), or None
        to differentiate ``v_world_mps``.
    """

    t_s: FloatArray
    q_rad: FloatArray
    dq_radps: FloatArray
    tau_nm: FloatArray
    R_world_head: FloatArray
    w_world_radps: FloatArray
    v_world_mps: FloatArray
    a_world_mps2: FloatArray | None = None

    def __post_init__(self) -> None:
        n = len(self.t_s)
        if n < 3:
            raise ContactError(f"need at least 3 samples for contact inference, got {n}")
        for name in ("q_rad", "dq_radps", "tau_nm", "R_world_head", "w_world_radps", "v_world_mps"):
            arr = getattr(self, name)
            if len(arr) != n:
                raise ContactError(f"{name} has {len(arr)} samples, t_s has {n}; resample to one clock")
            if not np.all(np.isfinite(arr)):
                raise ContactError(f"{name} holds non-finite values; drop or interpolate them first")
        if np.any(np.diff(self.t_s) <= 0):
            raise ContactError("t_s must be strictly increasing; sort and de-duplicate the samples")

    @property
    def u(self) -> FloatArray:
        """(N, 6 + J) generalised velocity [v_head, w_head, dq]."""
        return np.hstack([self.v_world_mps, self.w_world_radps, self.dq_radps])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])


@dataclass(frozen=True)
class Residual:
    """Estimated generalised external force at each sample.

    Attributes
    ----------
    t_s : (N,); r : (N, 6 + J) ``[force N (world), moment N m (world, about the head
    origin), joint torques N m]``; method : 'observer' | 'inverse-dynamics'.
    """

    t_s: FloatArray
    r: FloatArray
    method: str


@dataclass(frozen=True)
class Prepared:
    """A motion and the chain it drives, whose kinematics and rigid-body terms are computed on
    demand, :data:`TERMS_BLOCK` samples at a time (:meth:`blocks`, :meth:`state_rows`,
    :meth:`dynamics_rows`): no whole-trial (N, L, 3, 3) or (N, 6+J, 6+J) stack is kept. The
    head origin is put at zero: the dynamics do not depend on where the robot is."""

    motion: MotionInput
    model: ChainModel

    @property
    def n_samples(self) -> int:
        return len(self.motion.t_s)

    def blocks(self, reverse: bool = False) -> Iterator[slice]:
        """Consecutive slices of :data:`TERMS_BLOCK` samples covering the motion (last first if
        ``reverse``)."""
        n = self.n_samples
        starts = range(0, n, TERMS_BLOCK)
        for a in reversed(starts) if reverse else starts:
            yield slice(a, min(a + TERMS_BLOCK, n))

    def state_rows(self, rows: slice) -> ChainState:
        """Forward kinematics and velocities (:class:`ChainState`) of the samples ``rows``."""
        m = self.motion
        u = np.hstack([m.v_world_mps[rows], m.w_world_radps[rows], m.dq_radps[rows]])
        return chain_state(self.model, m.R_world_head[rows], np.zeros((len(u), 3)), m.q_rad[rows], u)

    def dynamics_rows(self, rows: slice) -> Dynamics:
        """Rigid-body terms (:class:`Dynamics`, mass matrices included) of the samples ``rows``."""
        return dynamics(self.model, self.state_rows(rows))

    @property
    def state(self) -> ChainState:
        """The chain state of every sample at once (for short motions: tests, plots)."""
        return self.state_rows(slice(None))

    def take(self, rows: slice) -> Prepared:
        """The same chain along the samples ``rows`` of the motion (e.g. every other one)."""
        return Prepared(motion_rows(self.motion, rows), self.model)


def motion_rows(motion: MotionInput, rows: slice | NDArray[np.int64]) -> MotionInput:
    """The samples ``rows`` (a slice, or sorted indices) of a motion."""
    m = motion
    return MotionInput(m.t_s[rows], m.q_rad[rows], m.dq_radps[rows], m.tau_nm[rows], m.R_world_head[rows],
                       m.w_world_radps[rows], m.v_world_mps[rows],
                       None if m.a_world_mps2 is None else m.a_world_mps2[rows])


def prepare(model: ChainModel, motion: MotionInput) -> Prepared:
    """The chain ``model`` along ``motion``, its terms computed block by block when read.

    Raises
    ------
    ContactError
        The motion has another number of joints than the model.
    """
    if motion.q_rad.shape[1] != model.n_joints:
        raise ContactError(f"motion has {motion.q_rad.shape[1]} joints, the model {model.n_joints}")
    return Prepared(motion, model)


def _actuation(motion: MotionInput) -> FloatArray:
    n = len(motion.t_s)
    return np.hstack([np.zeros((n, 6)), motion.tau_nm])


class _Carry(NamedTuple):
    """The observer's state at the last sample of a block: its time (s), momentum and ``beta``
    (6+J,), and residual (6+J,)."""

    t_s: float
    p: FloatArray
    beta: FloatArray
    r: FloatArray


def _observer_block(prep: Prepared, rows: slice, gain_per_s: float, carry: _Carry | None,
                    out: FloatArray) -> _Carry:
    """The observer's residual at the samples ``rows`` into ``out[rows]``, continuing from the
    sample before them (``carry``; None at the first sample, whose residual is 0)."""
    m = prep.motion
    d = prep.dynamics_rows(rows)
    p = d.p
    beta = np.hstack([np.zeros((len(p), 6)), m.tau_nm[rows]]) + d.coriolis_T_u - d.g
    t = m.t_s[rows]
    if carry is not None:  # the step into this block's first sample
        p, beta, t = np.vstack([carry.p, p]), np.vstack([carry.beta, beta]), np.r_[carry.t_s, t]
    dt = np.diff(t)
    drive = np.diff(p, axis=0) / dt[:, None] - 0.5 * (beta[1:] + beta[:-1])
    a = np.exp(-gain_per_s * dt)
    r = out[rows]
    prev = np.zeros(beta.shape[1]) if carry is None else carry.r
    k0 = 1 if carry is None else 0  # the trial's first sample keeps r = 0
    for k in range(k0, len(r)):
        i = k - k0  # the step ending at sample k
        r[k] = a[i] * prev + (1.0 - a[i]) * drive[i]
        prev = r[k]
    return _Carry(float(t[-1]), p[-1], beta[-1], r[-1])


def momentum_observer(prep: Prepared, gain_per_s: float = DEFAULT_OBSERVER_GAIN_PER_S) -> Residual:
    """Generalised-momentum observer, discretised exactly for a first-order lag.

    ``r_k = a r_(k-1) + (1 - a) [ (p_k - p_(k-1)) / dt - beta_mid ]`` with ``a = exp(-K dt)``,
    ``beta = S^T tau + C^T u - g``: the residual is ``tau_ext`` seen through a first-order
    low-pass of bandwidth ``K`` (time constant ``1/K``), and no velocity is differentiated
    (only the momentum, once, inside the integral). Run block by block, the last sample's
    momentum, ``beta`` and residual carried into the next block.
    """
    if gain_per_s <= 0:
        raise ContactError(f"observer gain {gain_per_s} /s must be positive")
    m = prep.motion
    r = np.zeros((len(m.t_s), prep.model.n_dof))
    carry = None
    for rows in prep.blocks():
        carry = _observer_block(prep, rows, gain_per_s, carry, r)
    return Residual(m.t_s, r, "observer")


def _central_diff(x: FloatArray, t_s: FloatArray) -> FloatArray:
    return np.gradient(x, t_s, axis=0)


def inverse_dynamics_residual(prep: Prepared) -> Residual:
    """``M u_dot + h - S^T tau`` with ``u_dot`` by central differences (head acceleration from
    the motion's ``a_world_mps2`` when given), block by block."""
    m = prep.motion
    u_dot = _central_diff(m.u, m.t_s)
    if m.a_world_mps2 is not None:
        u_dot[:, 0:3] = m.a_world_mps2
    act = _actuation(m)
    r = np.empty_like(act)
    for rows in prep.blocks():
        d = prep.dynamics_rows(rows)
        r[rows] = np.einsum("nij,nj->ni", d.M, u_dot[rows]) + d.h - act[rows]
    return Residual(m.t_s, r, "inverse-dynamics")


def quasi_static_residual(prep: Prepared) -> Residual:
    """``g(q) - S^T tau``: gravity and torques only, every inertial term dropped."""
    act = _actuation(prep.motion)
    r = np.empty_like(act)
    for rows in prep.blocks():
        r[rows] = prep.dynamics_rows(rows).g - act[rows]
    return Residual(prep.motion.t_s, r, "quasi-static")
