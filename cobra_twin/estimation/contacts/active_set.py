"""One sample's non-negative least squares by warm-started active sets (Lawson-Hanson).

The force fit's per-sample solver where samples depend on each other (the smoothing prior
pulls each toward the one before it) and its fallback where the batched dual
(:mod:`~cobra_twin.estimation.contacts.dual_nnls`) does not settle on a sample.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls

from cobra_twin.errors import ContactError

FloatArray = NDArray[np.float64]


def nnls_warm(G: FloatArray, c: FloatArray, passive: NDArray[np.bool_], max_iter: int = 30,
              tol: float = 1e-9) -> tuple[FloatArray, NDArray[np.bool_]] | None:
    """Non-negative least squares in normal-equation form, ``min x'Gx/2 - c'x, x >= 0``,
    started from a guessed passive (positive) set.

    Lawson-Hanson active-set steps from ``passive`` (the last sample's set: consecutive
    samples share most of it, so a few steps usually suffice). ``G`` must be positive
    definite (the ridge makes it so), and then the solution is unique. Returns the
    solution (K,) and its passive set, or None if ``max_iter`` steps did not converge.
    """
    k = len(c)
    scale = max(1.0, float(np.abs(c).max()))
    P = passive.copy()
    x = np.zeros(k)
    feasible = False
    for _ in range(max_iter):
        z = np.zeros(k)
        if P.any():
            idx = np.flatnonzero(P)
            try:
                z[idx] = np.linalg.solve(G[idx[:, None], idx], c[idx])
            except np.linalg.LinAlgError:
                return None
        neg = P & (z <= 0)
        if neg.any() and not feasible:
            P &= ~neg  # the guessed set: shrink it until its solution is positive
            continue
        if neg.any():
            # step from x toward z until the first passive variable hits zero, drop it
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(neg, x / (x - z), np.inf)
            alpha = float(np.clip(ratio.min(), 0.0, 1.0))
            x = x + alpha * (z - x)
            P &= x > tol * scale
            x[~P] = 0.0
            continue
        x = z
        feasible = True
        grad = c - G @ x
        grad[P] = -np.inf
        j = int(np.argmax(grad))
        if grad[j] <= tol * scale:
            return x, P
        P[j] = True
    return None


def solve_sample(Ad: FloatArray, r: FloatArray, diag2: FloatArray, c: FloatArray, warm: NDArray[np.bool_],
                  prior: FloatArray | None, t_s: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """One sample's NNLS in normal-equation form (``Ad`` (D, m) weighted design, ``r`` (D,)
    weighted residual, ``diag2`` (m,) squared ridge, ``c`` (m,) right-hand side), warm-started
    from ``warm``; from scratch in least-squares form if that cycles. ``prior``: the smoothing
    term's target (already scaled into ``c``), or None."""
    m = Ad.shape[1]
    G = Ad.T @ Ad
    G[np.arange(m), np.arange(m)] += diag2
    out = nnls_warm(G, c, warm)
    if out is not None:
        return out
    lhs = np.vstack([Ad, np.diag(np.sqrt(diag2))])
    rhs = np.concatenate([r, c * 0.0])
    if prior is not None:
        rhs[len(r):] = prior / np.sqrt(diag2)
    try:
        sol, _ = nnls(lhs, rhs, maxiter=50 * m)
    except RuntimeError as err:
        raise ContactError(f"force fit did not converge at t = {t_s:.3f} s: {err}") from err
    return sol, sol > 0
