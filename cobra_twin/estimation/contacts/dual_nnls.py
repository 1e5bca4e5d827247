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

#: Armijo sufficient-ascent fraction of the full Newton step
ARMIJO = 1e-4
#: steps of the line search where the full step fails, and the slope fraction it stops at
MAX_LINE_STEPS = 30
LINE_TOL = 1e-6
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
    """The samples still iterating, in the scaled variables ``y = sqrt(d) x`` (ridge 1):
    ``As = A / sqrt(d)`` (m, D, K), ``r`` (m, D), ``bs = b / sqrt(d)`` and ``keep`` (m, K),
    and their row numbers in the whole block (m,)."""

    As: FloatArray
    r: FloatArray
    bs: FloatArray
    keep: BoolArray
    rows: NDArray[np.intp]

    def take(self, sel: NDArray[np.intp] | BoolArray) -> _Block:
        """The samples ``sel`` of this block."""
        return _Block(self.As[sel], self.r[sel], self.bs[sel], self.keep[sel], self.rows[sel])


class _Point(NamedTuple):
    """The dual at a point ``u`` (m, D) of a block's samples: ``v = bs - As'u`` (m, K), the
    active edges S (m, K), the scaled primal ``y(u) = max(0, v)`` on S (m, K), ``g(u)`` (m,)
    and its gradient (m, D)."""

    u: FloatArray
    v: FloatArray
    active: BoolArray
    y: FloatArray
    g: FloatArray
    grad: FloatArray

    def take(self, sel: NDArray[np.intp] | BoolArray) -> _Point:
        """The samples ``sel`` of this point."""
        return _Point(self.u[sel], self.v[sel], self.active[sel], self.y[sel], self.g[sel], self.grad[sel])


def _evaluate(blk: _Block, u: FloatArray) -> _Point:
    """The dual's value and gradient at ``u`` (m, D) for the samples of ``blk``."""
    v = blk.bs - _rmatvec(blk.As, u)
    active = blk.keep & (v > 0)
    y = np.where(active, v, 0.0)
    g = -0.5 * (np.einsum("nd,nd->n", u, u + 2.0 * blk.r) + np.einsum("nk,nk->n", y, y))
    grad = _matvec(blk.As, y) - u - blk.r
    return _Point(u, v, active, y, g, grad)


def _solve_piece(blk: _Block, active: BoolArray, rhs: FloatArray, work: FloatArray) -> FloatArray:
    """``(I + As_S As_S')^-1 rhs`` (m, D) for the edges S = ``active`` (m, K), stacked;
    ``work`` at least as large as ``blk.As`` (reused for the masked design)."""
    m, D, K = blk.As.shape
    masked = np.multiply(blk.As, active[:, None, :], out=work[:m])
    H = np.matmul(masked, blk.As.transpose(0, 2, 1))
    H[:, np.arange(D), np.arange(D)] += 1.0
    out: FloatArray = np.asarray(np.linalg.solve(H, rhs[:, :, None]), np.float64)[:, :, 0]
    return out


def _newton_direction(blk: _Block, p: _Point, work: FloatArray) -> FloatArray:
    """Ascent direction (m, D): ``(I + As_S As_S') du = grad`` with S the active edges at ``p``."""
    return _solve_piece(blk, p.active, p.grad, work)


def _piece_maximiser(blk: _Block, active: BoolArray, work: FloatArray) -> FloatArray:
    """The maximiser (m, D) of the quadratic that equals the dual where exactly the edges
    ``active`` are active: ``(I + As_S As_S') u = As_S bs_S - r``."""
    return _solve_piece(blk, active, _matvec(blk.As, np.where(active, blk.bs, 0.0)) - blk.r, work)


class _Line(NamedTuple):
    """The dual along ``u + t du`` from a point ``p``, for steps ``t`` at O(K) a sample (no
    product with the design): ``phi(t) - phi(0) = -t a - t^2 q / 2 - sum_S' (max(0, v - t w)^2
    - y^2) / 2`` with ``w = As'du``, ``a = du'(u + r)``, ``q = du'du``; ``slope = phi'(0)``."""

    v: FloatArray
    w: FloatArray
    keep: BoolArray
    y: FloatArray
    a: FloatArray
    q: FloatArray
    slope: FloatArray

    def gain(self, t: FloatArray) -> FloatArray:
        """``phi(t) - phi(0)`` (m,) at steps ``t`` (m,)."""
        z = np.where(self.keep, np.maximum(self.v - t[:, None] * self.w, 0.0), 0.0)
        out: FloatArray = -t * self.a - 0.5 * t**2 * self.q - 0.5 * (np.einsum("nk,nk->n", z, z)
                                                                     - np.einsum("nk,nk->n", self.y, self.y))
        return out

    def derivatives(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``phi'(t)`` and ``phi''(t)`` (m,) at steps ``t`` (m,)."""
        z = np.where(self.keep, np.maximum(self.v - t[:, None] * self.w, 0.0), 0.0)
        d1: FloatArray = np.einsum("nk,nk->n", self.w, z) - self.a - t * self.q
        d2: FloatArray = -self.q - np.einsum("nk,nk->n", self.w**2, z > 0)
        return d1, d2

    def take(self, sel: NDArray[np.intp]) -> _Line:
        """The samples ``sel`` of this line."""
        return _Line(self.v[sel], self.w[sel], self.keep[sel], self.y[sel], self.a[sel], self.q[sel], self.slope[sel])


def _maximise(line: _Line) -> FloatArray:
    """The step (m,) in (0, 1] that maximises the dual along each line: the root of the
    piecewise-linear, decreasing ``phi'`` by Newton steps kept inside a bracket (bisection
    where a step leaves it); a piece without a kink is solved in one step."""
    m = len(line.a)
    lo, hi, t = np.zeros(m), np.ones(m), np.ones(m)
    moving = np.ones(m, bool)  # a sample stops once its slope is small: its step is its own
    for _ in range(MAX_LINE_STEPS):
        d1, d2 = line.derivatives(t)
        up = d1 > 0
        lo, hi = np.where(up, t, lo), np.where(up, hi, t)
        moving &= np.abs(d1) > LINE_TOL * line.slope
        if not moving.any():
            break
        with np.errstate(divide="ignore", invalid="ignore"):
            nt = t - d1 / d2
        t = np.where(moving, np.where((nt > lo) & (nt < hi), nt, 0.5 * (lo + hi)), t)
    return t


def _step_length(blk: _Block, p: _Point, du: FloatArray) -> tuple[FloatArray, BoolArray]:
    """The step (m,) along ``du`` from ``p``: the full Newton step where it ascends enough
    (Armijo), else the maximiser along the line; and, per sample, whether it was the full step."""
    line = _Line(p.v, _rmatvec(blk.As, du), blk.keep, p.y, np.einsum("nd,nd->n", du, p.u + blk.r),
                 np.einsum("nd,nd->n", du, du), np.einsum("nd,nd->n", p.grad, du))
    full = line.gain(np.ones(len(du))) >= ARMIJO * line.slope
    t = np.ones(len(du))
    short = np.flatnonzero(~full)
    if len(short):
        t[short] = _maximise(line.take(short))
    return t, full


def dual_nnls(A: FloatArray, r: FloatArray, d: FloatArray, b: FloatArray | None = None,
              keep: BoolArray | None = None, guess: BoolArray | None = None, max_iter: int = 60) -> DualSolution:
    """Solve the block of ridge-regularised NNLS problems of the module doc.

    Parameters
    ----------
    A : (n, D, K) design of each sample (rows already weighted).
    r : (n, D) right-hand side of each sample (weighted like ``A``).
    d : (n, K) ridge (squared weights of the regularising rows), all positive.
    b : (n, K) extra linear term (e.g. a smoothing prior's pull), zero if None.
    keep : (n, K) edges allowed to carry force; all if None.
    guess : (n, K) edges expected to carry force (e.g. a neighbouring sample's ``x > 0``):
        the iteration starts at the maximiser of the dual's piece on that set, done at once
        where the guess is right; at ``u = -r`` (the dual of ``x = 0``) if None.
    max_iter : Newton steps before the samples still iterating are given up
        (``converged`` False: solve them another way).
    """
    sd = np.sqrt(d)
    sol = scaled_dual_nnls(A / sd[:, None, :], r, None if b is None else b / sd, keep, guess, max_iter)
    return sol._replace(x=sol.x / sd)


def scaled_dual_nnls(As: FloatArray, r: FloatArray, bs: FloatArray | None = None, keep: BoolArray | None = None,
                     guess: BoolArray | None = None, max_iter: int = 60,
                     work: FloatArray | None = None) -> DualSolution:
    """:func:`dual_nnls` with the ridge scaled out: in ``y = sqrt(d) x`` the problem has
    design ``As = A / sqrt(d)`` (n, D, K), linear term ``bs = b / sqrt(d)`` (n, K) and ridge 1;
    the solution's ``x`` is ``y``. ``work``: a buffer at least (n, D, K) to reuse across calls
    (one is allocated if None)."""
    n, D, K = As.shape
    blk = _Block(As, r, np.zeros((n, K)) if bs is None else bs, np.ones((n, K), bool) if keep is None else keep,
                 np.arange(n))
    work = np.empty_like(As) if work is None else work
    x = np.zeros((n, K))
    u = np.zeros((n, D))
    converged = np.zeros(n, bool)
    scale = GRAD_TOL * (1.0 + np.abs(r).max(axis=1))
    if guess is None:
        new, done = _evaluate(blk, -r), np.zeros(n, bool)
    else:
        new = _evaluate(blk, _piece_maximiser(blk, guess & blk.keep, work))
        done = (new.active == (guess & blk.keep)).all(axis=1)
    steps = 0
    while True:
        x[blk.rows[done]] = new.y[done]
        u[blk.rows[done]] = new.u[done]
        converged[blk.rows[done]] = True
        blk, p = (blk.take(~done), new.take(~done)) if done.any() else (blk, new)
        if not len(blk.rows) or steps == max_iter:
            break
        steps += 1
        du = _newton_direction(blk, p, work)
        t, full = _step_length(blk, p, du)
        new = _evaluate(blk, p.u + t[:, None] * du)
        done = (full & (new.active == p.active).all(axis=1)) | (np.abs(new.grad).max(axis=1) <= scale[blk.rows])
    return DualSolution(x, u, converged, steps)
