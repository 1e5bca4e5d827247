"""The batched dual NNLS finds the exact solution of every sample's problem."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import nnls

from cobra_twin.estimation.contacts.dual_nnls import dual_nnls


def _problems(seed: int, n: int = 60, D: int = 17, K: int = 48) -> tuple[np.ndarray, ...]:
    """Random blocks scaled like the force fit's (:mod:`isolate`): a wide design, rows
    weighted by noise floors of different sizes, a ridge from 1 / (robot weight) to ten
    times that."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, D, K)) * rng.uniform(1.0, 30.0, (n, D, 1))
    r = rng.normal(size=(n, D)) * 100.0
    d = rng.uniform(0.02, 0.2, (n, K)) ** 2
    return A, r, d


def _reference(A: np.ndarray, r: np.ndarray, d: np.ndarray, b: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Each sample by scipy's NNLS in least-squares form, on its kept columns only."""
    x = np.zeros(d.shape)
    for i in range(len(A)):
        cols = np.flatnonzero(keep[i])
        s = np.sqrt(d[i, cols])
        lhs = np.vstack([A[i][:, cols], np.diag(s)])
        x[i, cols], _ = nnls(lhs, np.r_[r[i], b[i, cols] / s], maxiter=5000)
    return x


@pytest.mark.parametrize("seed", [0, 1])
def test_matches_scipy_nnls(seed: int) -> None:
    A, r, d = _problems(seed)
    sol = dual_nnls(A, r, d)
    assert sol.converged.all()
    x_ref = _reference(A, r, d, np.zeros_like(d), np.ones(d.shape, bool))
    np.testing.assert_allclose(sol.x, x_ref, rtol=0, atol=1e-9 * np.abs(x_ref).max())
    np.testing.assert_allclose(sol.u, np.einsum("ndk,nk->nd", A, sol.x) - r, atol=1e-8 * np.abs(r).max())
    assert (sol.x > 0).any(axis=1).all() and (sol.x == 0).any(axis=1).all()  # the bounds are active


def test_linear_term_dropped_columns_and_guessed_sets() -> None:
    A, r, d = _problems(3)
    rng = np.random.default_rng(4)
    b = rng.uniform(0.0, 1.0, d.shape) * np.sqrt(d) * 20.0
    keep = rng.random(d.shape) < 0.7
    # a third of the columns dropped leaves fewer than D to share the load, where the
    # dual's curvature ranges widest and Newton needs most steps: allow them
    sol = dual_nnls(A, r, d, b, keep, max_iter=200)
    assert sol.converged.all()
    x_ref = _reference(A, r, d, b, keep)
    np.testing.assert_allclose(sol.x, x_ref, rtol=0, atol=1e-9 * np.abs(x_ref).max())
    assert (sol.x[~keep] == 0).all()
    for guess in (sol.x > 0, np.roll(sol.x > 0, 1, axis=0), ~keep):  # right, a neighbour's, wrong
        warm = dual_nnls(A, r, d, b, keep, guess=guess, max_iter=200)
        assert warm.converged.all()
        np.testing.assert_allclose(warm.x, x_ref, rtol=0, atol=1e-9 * np.abs(x_ref).max())
    assert dual_nnls(A, r, d, b, keep, guess=sol.x > 0).iterations == 0  # the right set: no Newton step


def test_unconverged_samples_are_flagged() -> None:
    A, r, d = _problems(5)
    sol = dual_nnls(A, r, d, max_iter=1)
    assert not sol.converged.all()
    assert (sol.x[~sol.converged] == 0).all()
