"""IMU propagation of the error-state filter's nominal state and covariance (Sola 2017, sec. 5):
the state one run carries (:class:`FilterState`), one step or a whole block of steps with no
measurement inside (:class:`Propagator`), and the tape the smoother needs of each step."""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation import so3
from cobra_twin.estimation.measurements import N_ERR

if TYPE_CHECKING:
    from cobra_twin.estimation.eskf_config import EskfConfig
    from cobra_twin.estimation.smoother import SmootherTape

F64 = NDArray[np.float64]

__all__ = ["FilterState", "PropagatedBlock", "Propagator"]


class FilterState:
    """Mutable nominal state + covariance inside one run (never leaves :func:`~cobra_twin.estimation.eskf.run_eskf`)."""

    def __init__(self, p: F64, v: F64, R: F64, ba: F64, bg: F64, P: F64) -> None:
        self.p, self.v, self.R, self.ba, self.bg, self.P = p, v, R, ba, bg, P
        self.clone_t_s: float | None = None
        self.clone_p = np.zeros(3)
        self.clone_R = np.eye(3)

    @property
    def n(self) -> int:
        result: int = self.P.shape[0]
        return result



class Propagator:
    """IMU propagation of nominal state and covariance (local attitude error)."""

    def __init__(self, cfg: EskfConfig) -> None:
        n = cfg.noise
        self.g = np.array([0.0, 0.0, -cfg.gravity_mps2])
        self.q_rate = np.concatenate([np.zeros(3), np.full(3, n.accel_noise**2), np.full(3, n.gyro_noise**2),
                                      np.full(3, n.accel_bias_walk**2), np.full(3, n.gyro_bias_walk**2)])
        self.F = np.eye(N_ERR)
        self.F21 = np.eye(N_ERR + 6)
        self.n_steps = 0
        self.tape: SmootherTape | None = None

    @staticmethod
    def _dt_diagonals(F: F64) -> tuple[F64, F64]:
        """Writable views of the diagonals of F's dp/dv block (set to dt) and dth/dbg block (-dt):
        basic strided slices of F's flat view, written in one call each (F is C-ordered, square)."""
        n = F.shape[0]
        flat = F.reshape(-1)
        return flat[3:3 * n + 6:n + 1], flat[6 * n + 12:8 * n + 15:n + 1]

    def step(self, x: FilterState, a_m: F64, w_m: F64, dt: float, q_extra: F64 | None = None) -> None:
        a = a_m - x.ba
        R = x.R
        acc_w = R @ a + self.g
        x.p = x.p + dt * (x.v + (0.5 * dt) * acc_w)
        x.v = x.v + dt * acc_w
        dR = so3.exp((w_m - x.bg) * dt)
        x.R = R @ dR
        self.n_steps += 1
        if self.n_steps % 200 == 0:  # keep R orthonormal against round-off
            u, _, vt = np.linalg.svd(x.R)
            x.R = u @ vt
        # one F of the full size (identity over the clone block): two small matmuls beat
        # assembling the blocks in Python
        F = self.F if x.n == N_ERR else self.F21
        dp_dv, dth_dbg = self._dt_diagonals(F)
        dp_dv[:], dth_dbg[:] = dt, -dt
        F[3:6, 6:9] = (R @ so3.skew(a)) * -dt
        F[3:6, 9:12] = R * -dt
        F[6:9, 6:9] = dR.T
        Pn = F @ x.P @ F.T
        # the diagonal's first N_ERR entries, a strided view (Pn is a fresh C-ordered product)
        Pn.reshape(-1)[:N_ERR * (x.n + 1):x.n + 1] += self.q_rate * dt if q_extra is None \
            else self.q_rate * dt + q_extra
        x.P = Pn
        if self.tape is not None:
            self.tape.step(dt, F[3:6, 6:9], F[3:6, 9:12], F[6:9, 6:9])


    def run(self, x: FilterState, a_m: F64, w_m: F64, dt: F64) -> PropagatedBlock:
        """:meth:`step` over ``n`` whole IMU intervals with no measurement or gap inside:
        ``a_m``, ``w_m`` (n, 3), ``dt`` (n,). The biases are constant over them, so the
        nominal state is computed for the whole block at once (the same formulas; the sums
        of p and v in the same order); only the covariance is stepped per sample."""
        n = len(dt)
        a = a_m - x.ba
        dR = so3.exp_many((w_m - x.bg) * dt[:, None])
        R = np.empty((n + 1, 3, 3))
        R[0] = x.R
        for k in range(n):
            Rk = R[k] @ dR[k]
            self.n_steps += 1
            if self.n_steps % 200 == 0:  # keep R orthonormal against round-off
                u, _, vt = np.linalg.svd(Rk)
                Rk = u @ vt
            R[k + 1] = Rk
        acc_w = np.einsum("nij,nj->ni", R[:-1], a) + self.g
        dt1 = dt[:, None]
        v = np.cumsum(np.vstack([x.v[None], dt1 * acc_w]), axis=0)  # (v0 + d0) + d1 ...: step order
        p = np.cumsum(np.vstack([x.p[None], dt1 * (v[:-1] + (0.5 * dt1) * acc_w)]), axis=0)
        FA = np.matmul(R[:-1], so3.skew_many(a)) * -dt[:, None, None]
        FR = R[:-1] * -dt[:, None, None]
        dRT = dR.transpose(0, 2, 1)
        qd = self.q_rate[None, :] * dt1
        F = self.F if x.n == N_ERR else self.F21
        # per step, F's rows 3:6 from column 6 are [FA | FR] (one write), its dt diagonals two
        # strided writes, and Q's diagonal one in-place add on the product's strided diagonal:
        # the same values as whole-array fancy indexing, in fewer numpy calls per step
        FAR = np.concatenate([FA, FR], axis=2)
        dp_dv, dth_dbg = self._dt_diagonals(F)
        neg_dt = -dt
        m = x.n + 1
        P = x.P
        P_all = np.empty((n, x.n, x.n))
        for k in range(n):
            dp_dv[:], dth_dbg[:] = dt[k], neg_dt[k]
            F[3:6, 6:12] = FAR[k]
            F[6:9, 6:9] = dRT[k]
            P = F @ P @ F.T
            P.reshape(-1)[:N_ERR * m:m] += qd[k]
            P_all[k] = P
        x.p, x.v, x.R, x.P = p[-1].copy(), v[-1].copy(), R[-1].copy(), P
        return PropagatedBlock(p[1:], v[1:], R[1:], P_all, dt, FA, FR, dRT)


class PropagatedBlock(NamedTuple):
    """States after each step of :meth:`Propagator.run`: p, v (n, 3), R (n, 3, 3), P (n, m, m);
    and the steps' dt (n,) and F blocks FA = F[v, th], FR = F[v, ba], dRT = F[th, th] (n, 3, 3)."""

    p: F64
    v: F64
    R: F64
    P: F64
    dt: F64
    FA: F64
    FR: F64
    dRT: F64
