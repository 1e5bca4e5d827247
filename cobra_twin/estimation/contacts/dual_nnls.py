"""Many small ridge-regularised non-negative least squares at once, through their dual.

Each sample ``i`` of a block poses

    min_x  1/2 ||A_i x - r_i||^2 + 1/2 sum_k d_ik x_k^2 - b_i' x,   x >= 0, x_k = 0 off ``keep_i``

with ``A_i`` (D, K), D (the residual's 17 rows) much smaller than K (the friction-cone edges,
96), and ``d_i > 0`` (the ridge), so the problem is strictly convex and its solution unique.
Its Lagrange dual in the D-vector ``u = A x - r`` is

    max_u  g(u) = -1/2 ||u||^2 - u'r - 1/2 sum_k max(0, v_k)^2 / d_k,   v = b - A'u,

concave, continuously differentiable and piecewise quadratic, with ``x(u) = max(0, v) / d``.
A semismooth Newton method on ``g`` (generalised Hessian ``-(I + A_S diag(1/d_S) A_S')``, S the
edges with ``v_k > 0``) solves one D x D system per step: the same size for every sample
whatever its active set, so a whole block takes each step as one stacked
``np.linalg.solve`` of (n, D, D). An Armijo backtracking keeps the ascent global; once a full
step leaves the active set unchanged, the step landed on the stationary point of the quadratic
piece it was taken on, which is then the maximiser, and ``x(u)`` the exact primal solution
(the same one any exact NNLS finds, up to rounding).

This replaces a per-sample Lawson-Hanson loop in Python (about ten small solves per sample)
by about as many numpy calls per block of samples.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Armijo sufficient-ascent fraction and the number of step halvings tried
ARMIJO = 1e-4
MAX_HALVINGS = 40
#: gradient norm, relative to the row scale, accepted as stationary when the active set
#: still flips on edges at the kink (``v_k`` within rounding of 0)
GRAD_TOL = 1e-12


class DualSolution(NamedTuple):
    """Solutions of a block of problems.

    Attributes
    ----------
    x : (n, K) primal solutions (zero where not converged).
    u : (n, D) dual solutions, ``A x - r`` (a warm start for a neighbouring sample).
    converged : (n,) True where the Newton iteration reached the maximiser.
    iterations : Newton steps taken by the slowest sample.
    """

    x: FloatArray
    u: FloatArray
    converged: BoolArray
    iterations: int


def _matvec(M: FloatArray, v: FloatArray) -> FloatArray:
    """Stacked ``M_i @ v_i``: (n, a, b) times (n, b) -> (n, a)."""
    out: FloatArray = np.matmul(M, v[:, :, None])[:, :, 0]
    return out


def _rmatvec(M: FloatArray, v: FloatArray) -> FloatArray:
    """Stacked ``M_i' @ v_i``: (n, a, b) and (n, a) -> (n, b)."""
    out: FloatArray = np.matmul(v[:, None, :], M)[:, 0, :]
    return out


class _Block(NamedTuple):
    """The data of the samples still iterating: ``A`` (m, D, K), ``r`` (m, D), ``d``, ``b``,
    ``keep`` (m, K), and their row numbers in the whole block (m,)."""

    A: FloatArray
    r: FloatArray
    d: FloatArray
    b: FloatArray
    keep: BoolArray
    rows: NDArray[np.intp]

    def take(self, sel: NDArray[np.intp] | BoolArray) -> _Block:
        """The samples ``sel`` of this block."""
        return _Block(self.A[sel], self.r[sel], self.d[sel], self.b[sel], self.keep[sel], self.rows[sel])


class _Point(NamedTuple):
    """The dual at a point ``u`` (m, D) of a block's samples: ``v = b - A'u`` (m, K), the active
    edges S (m, K), the primal ``x(u)`` (m, K), ``g(u)`` (m,) and its gradient (m, D)."""

    u: FloatArray
    active: BoolArray
    x: FloatArray
    g: FloatArray
    grad: FloatArray

    def take(self, sel: NDArray[np.intp] | BoolArray) -> _Point:
        """The samples ``sel`` of this point."""
        return _Point(self.u[sel], self.active[sel], self.x[sel], self.g[sel], self.grad[sel])


def _evaluate(blk: _Block, u: FloatArray) -> _Point:
    """The dual's value and gradient at ``u`` (m, D) for the samples of ``blk``."""
    v = blk.b - _rmatvec(blk.A, u)
    active = blk.keep & (v > 0)
    vp = np.where(active, v, 0.0)
    x = vp / blk.d
    g = -0.5 * np.einsum("nd,nd->n", u, u + 2.0 * blk.r) - 0.5 * np.einsum("nk,nk->n", vp, x)
    grad = _matvec(blk.A, x) - u - blk.r
    return _Point(u, active, x, g, grad)


def _newton_direction(blk: _Block, p: _Point) -> FloatArray:
    """Ascent direction (m, D): ``(I + A_S diag(1/d_S) A_S') du = grad``, stacked."""
    D = blk.A.shape[1]
    H = np.matmul(blk.A * (p.active / blk.d)[:, None, :], blk.A.transpose(0, 2, 1))
    H[:, np.arange(D), np.arange(D)] += 1.0
    du: FloatArray = np.asarray(np.linalg.solve(H, p.grad[:, :, None]), np.float64)[:, :, 0]
    return du


def _line_search(blk: _Block, p: _Point, du: FloatArray) -> tuple[_Point, BoolArray]:
    """Armijo backtracking from ``p`` along ``du``: the accepted points and, per sample,
    whether the full step was taken."""
    slope = np.einsum("nd,nd->n", p.grad, du)
    new = _evaluate(blk, p.u + du)
    ok = new.g >= p.g + ARMIJO * slope
    full = ok.copy()
    step = 1.0
    for _ in range(MAX_HALVINGS):
        if ok.all():
            break
        step *= 0.5
        bad = np.flatnonzero(~ok)
        trial = _evaluate(blk.take(bad), p.u[bad] + step * du[bad])
        good = trial.g >= p.g[bad] + ARMIJO * step * slope[bad]
        for a, t in zip(new, trial):
            a[bad[good]] = t[good]
        ok[bad[good]] = True
    return new, full


def dual_nnls(A: FloatArray, r: FloatArray, d: FloatArray, b: FloatArray | None = None,
              keep: BoolArray | None = None, u0: FloatArray | None = None, max_iter: int = 60) -> DualSolution:
    """Solve the block of ridge-regularised NNLS problems of the module doc.

    Parameters
    ----------
    A : (n, D, K) design of each sample (rows already weighted).
    r : (n, D) right-hand side of each sample (weighted like ``A``).
    d : (n, K) ridge (squared weights of the regularising rows), all positive.
    b : (n, K) extra linear term (e.g. a smoothing prior's pull), zero if None.
    keep : (n, K) edges allowed to carry force; all if None.
    u0 : (n, D) starting point of the dual (e.g. a neighbouring sample's ``u``); ``-r``
        (the dual of ``x = 0``) if None.
    max_iter : Newton steps before the samples still iterating are given up
        (``converged`` False: solve them another way).
    """
    n, D, K = A.shape
    blk = _Block(A, r, d, np.zeros((n, K)) if b is None else b, np.ones((n, K), bool) if keep is None else keep,
                 np.arange(n))
    x = np.zeros((n, K))
    u = np.zeros((n, D))
    converged = np.zeros(n, bool)
    scale = GRAD_TOL * (1.0 + np.abs(r).max(axis=1))
    p = _evaluate(blk, -r if u0 is None else u0)
    steps = 0
    while len(blk.rows) and steps < max_iter:
        steps += 1
        new, full = _line_search(blk, p, _newton_direction(blk, p))
        done = (full & (new.active == p.active).all(axis=1)) | (np.abs(new.grad).max(axis=1) <= scale[blk.rows])
        x[blk.rows[done]] = new.x[done]
        u[blk.rows[done]] = new.u[done]
        converged[blk.rows[done]] = True
        if done.any():
            blk, p = blk.take(~done), new.take(~done)
        else:
            p = new
    return DualSolution(x, u, converged, steps)
