"""Which links touch: non-negative contact forces in the friction cone that explain a residual.

At every sample the 17-dof residual ``r`` (head rows from the IMU-driven floating base, joint
rows from the torques) is explained by forces at candidate points under each link (the
lowest points of its shell at ``points_per_link`` stations along the body), each force a
non-negative combination of the edges of a linearised friction cone (a 4-sided pyramid with
the ground normal, world z). The per-sample problem is a small non-negative least squares,
solved for a whole block of samples at once through its 17-dimensional dual
(:mod:`~cobra_twin.estimation.contacts.dual_nnls`; with the smoothing prior, sample by
sample by warm-started active sets), rows weighted by the residual's measured noise floor, with a
ridge that grows with the link's kinematic gap: the height of its lowest point above the
lowest point of the whole body, from joint angles and head attitude alone. That is the
complementarity of the paper's contact-implicit formulation (``g_i f_N,i = 0``,
"Contact-Implicit Path Planning") in soft form: a link high above the ground needs strong
evidence to carry force.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.active_set import nnls_warm as nnls_warm  # re-exported
from cobra_twin.estimation.contacts.active_set import solve_sample
from cobra_twin.estimation.contacts.dual_nnls import scaled_dual_nnls
from cobra_twin.estimation.contacts.dynamics import G_WORLD_MPS2, ChainModel, ChainState, cross3
from cobra_twin.estimation.contacts.junction import is_round_shell, junction_keep
from cobra_twin.estimation.contacts.residual import Prepared, Residual

FloatArray = NDArray[np.float64]

# height difference (m) over which the shell's support point moves from a face's centre to its
# lower edge: 1 mm, a 2 degree roll of the 6 cm flat underside
FLAT_SUPPORT_SOFTNESS_M = 1e-3


@dataclass(frozen=True)
class IsolationConfig:
    """Parameters of the per-sample force fit (physical defaults, no per-trial tuning).

    Attributes
    ----------
    points_per_link : candidate points along each link (1 = centre only).
    point_spread : their stations, as a fraction of the module length either side of the centre.
    mu : friction coefficient of the cone: above the paper's static 0.7 ("Simulations"),
        because granular drag on a sunk link is not bounded by Coulomb friction and the
        cone also absorbs lateral model error (paper campaign seed 0, state F1 rigid/sand:
        0.845/0.855 at 0.7, 0.856/0.866 at 1.0).
    gap_scale_m : gap at which the ridge on a link's forces has grown tenfold; None turns
        the kinematic gap prior off (torque residual alone).
    prior_force_fraction : ridge scale, as a fraction of the robot's weight.
    noise_floor_fraction : lower bound on a row's noise, as a fraction of its RMS, so that a
        noiseless row cannot take all the weight.
    fit_ground_plane : measure gaps from a plane fitted under the body (see
        :func:`kinematic_gap`) rather than from the level plane through the lowest point.
    smooth_force_n : force change per sample (N) that costs as much as one noise-floor unit
        of misfit: the fit is run forward and backward in time, each step pulled toward the
        step before, and the two averaged; None fits each sample alone.
    drop_gap_factor : leave out of the fit the links whose gap exceeds this many
        ``gap_scale_m`` (faster); None (default) keeps them: on the synthetic campaign the
        small forces they take soak up model error that would otherwise be put on the
        links at the ground (paper campaign seed 0, state F1 rigid/sand 0.856/0.866 ->
        0.854/0.863 with 5).
    junction_margin_m : on a round shell, at each joint only the lower of the two links' points
        there may carry load where the other lies more than this much (m) higher (see
        :mod:`~cobra_twin.estimation.contacts.junction`); None (default): off.
    """

    points_per_link: int = 2
    point_spread: float = 0.35
    mu: float = 1.0
    gap_scale_m: float | None = 0.01
    prior_force_fraction: float = 1.0
    noise_floor_fraction: float = 0.02
    fit_ground_plane: bool = True
    smooth_force_n: float | None = None
    drop_gap_factor: float | None = None
    junction_margin_m: float | None = None

    def __post_init__(self) -> None:
        if self.points_per_link < 1:
            raise ContactError(f"points_per_link is {self.points_per_link}; use at least 1")
        if self.mu <= 0:
            raise ContactError(f"friction coefficient mu is {self.mu}; it must be positive")
        if self.gap_scale_m is not None and self.gap_scale_m <= 0:
            raise ContactError(f"gap_scale_m is {self.gap_scale_m}; give a positive length or None")
        if self.junction_margin_m is not None and not self.junction_margin_m >= 0:
            raise ContactError(f"junction_margin_m is {self.junction_margin_m}; give a length >= 0 m or None (off)")


@dataclass(frozen=True)
class ForceEstimate:
    """Per-link contact forces explaining a residual.

    Attributes
    ----------
    t_s : (N,); fn_n : (N, L) normal force per link, N; f_world_n : (N, L, 3) total force per
    link, world; gap_m : (N, L) kinematic gap of each link's lowest candidate point;
    row_noise : (6 + J,) noise floor used to weight each residual row; fit_rms : (N,)
    weighted RMS misfit of the fit; method : the residual's method.
    """

    t_s: FloatArray
    fn_n: FloatArray
    f_world_n: FloatArray
    gap_m: FloatArray
    row_noise: FloatArray
    fit_rms: FloatArray
    method: str


def candidate_points(model: ChainModel, prep: Prepared, config: IsolationConfig) -> FloatArray:
    """Lowest shell points at stations along each link, (N, L, P, 3) world, head origin at 0.

    With the model's shell profile the lowest vertex of the cross-section at each station
    (the flat underside rocks onto an edge as the link rolls, 1 cm of height the round
    shell would miss); without it, the lowest point of a round shell of ``radius_m``.
    Computed block by block (:meth:`Prepared.blocks`), the per-vertex offsets of one block at a time.
    """
    return np.concatenate([shell_points(model, prep.state_rows(rows), config) for rows in prep.blocks()]
                          or [np.zeros((0, model.n_links, config.points_per_link, 3))])


def shell_points(model: ChainModel, st: ChainState, config: IsolationConfig) -> FloatArray:
    """:func:`candidate_points` of the samples of one chain state (n, L, P, 3)."""
    axis = np.matmul(st.R_world_link, np.asarray(model.body_axis_link, float))  # (n, L, 3)
    p = config.points_per_link
    stations = np.zeros(1) if p == 1 else np.linspace(-config.point_spread, config.point_spread, p)
    s = stations * model.module_length_m
    centres = st.com_world[:, :, None, :] + s[None, None, :, None] * axis[:, :, None, :]
    if model.shell_profile_yz is not None:
        prof = np.asarray(model.shell_profile_yz, float)  # (K, 2): link y, z
        # world offset of each profile vertex: y along the link's y axis, z along its z axis
        off = np.matmul(st.R_world_link[..., :, 1:3], prof.T)  # (N, L, 3, K)
        # a soft minimum over the vertices: on the flat (both chord ends lowest) the point is
        # the centre of the flat, as the centre of pressure of a face resting on the ground;
        # a degree or two of roll moves it onto the lower edge
        dz = off[..., 2, :] - off[..., 2, :].min(axis=2, keepdims=True)
        w = np.exp(-dz / FLAT_SUPPORT_SOFTNESS_M)
        low = np.matmul(off, (w / w.sum(axis=2, keepdims=True))[..., None])[..., 0]  # (N, L, 3)
        flat: FloatArray = centres + low[:, :, None, :]
        return flat
    down = np.array([0.0, 0.0, -1.0])
    d = down - np.einsum("nli,i->nl", axis, down)[..., None] * axis
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    d = np.where(norm > 1e-6, d / np.maximum(norm, 1e-12), down)  # body axis vertical: straight down
    round_: FloatArray = centres + model.radius_m * d[:, :, None, :]
    return round_


def kinematic_gap(lowest_world: FloatArray, select_m: float = 0.02, tilt_prior_rad: float = 0.05,
                  iterations: int = 3) -> FloatArray:
    """Height (N, L) of each link's lowest point above a ground plane fitted under the body.

    The plane starts level (world z from the head attitude) through the lowest point; then,
    ``iterations`` times, it is refitted by least squares through the links within
    ``select_m`` of it, its tilt held toward level with a prior of ``tilt_prior_rad`` (a few
    contacts in a line leave the tilt about that line to the prior). This absorbs the IMU's
    attitude error and a gentle slope. Gaps are shifted so that the lowest link sits at 0.

    Parameters
    ----------
    lowest_world : (N, L, 3) lowest candidate point per link, world axes.
    """
    x, y, z = lowest_world[..., 0], lowest_world[..., 1], lowest_world[..., 2]
    n = len(z)
    a = np.zeros(n)
    b = np.zeros(n)
    c = z.min(axis=1)
    prior = 1.0 / tilt_prior_rad**2
    for _ in range(iterations):
        gap = z - (a[:, None] * x + b[:, None] * y + c[:, None])
        gap = gap - gap.min(axis=1, keepdims=True)
        w = (gap < select_m).astype(float) / select_m**2  # a point's weight: 1 / (select_m)^2
        A = np.stack([x, y, np.ones_like(x)], axis=-1)  # (N, L, 3)
        wA = w[..., None] * A
        N_ = np.matmul(wA.transpose(0, 2, 1), A) + np.diag([prior, prior, 1e-9])
        rhs = np.matmul(z[:, None, :], wA)[:, 0]
        sol = np.linalg.solve(N_, rhs[..., None])[..., 0]
        a, b, c = sol[:, 0], sol[:, 1], sol[:, 2]
    gap = z - (a[:, None] * x + b[:, None] * y + c[:, None])
    out: FloatArray = gap - gap.min(axis=1, keepdims=True)
    return out


def link_gaps(points: FloatArray, fit_ground_plane: bool = True) -> FloatArray:
    """Kinematic gap (N, L) of each link's lowest candidate point (``points`` (N, L, P, 3)
    from :func:`candidate_points`): above a plane fitted under the body (see
    :func:`kinematic_gap`), or above the level plane through the lowest point."""
    lowest = np.take_along_axis(points, points[..., 2].argmin(axis=2)[:, :, None, None], axis=2)[:, :, 0]
    if fit_ground_plane:
        return kinematic_gap(lowest)
    level: FloatArray = lowest[..., 2] - lowest[..., 2].min(axis=1, keepdims=True)
    return level


def _generators(mu: float) -> FloatArray:
    """Edges (4, 3) of the friction pyramid about world z."""
    return np.array([[mu, 0, 1.0], [-mu, 0, 1.0], [0, mu, 1.0], [0, -mu, 1.0]])


def noise_floor(r: FloatArray, floor_fraction: float) -> FloatArray:
    """Per-row white-noise level (6 + J,) of a residual: MAD of first differences / sqrt 2,
    bounded below by ``floor_fraction`` of the row's RMS and by 0.01 (N or N m)."""
    step = np.diff(r, axis=0)
    np.abs(step, out=step)
    mad = 1.4826 * np.median(step, axis=0, overwrite_input=True) / np.sqrt(2.0)  # no copy of it
    del step
    rms = np.sqrt(np.mean(r**2, axis=0))
    # and never below 0.01 N / N m: a row that is exactly zero must not take infinite weight
    floor: FloatArray = np.maximum(mad, np.maximum(floor_fraction * rms, 0.01))
    return floor


#: the unsmoothed fit solves every GUESS_STRIDE-th sample from scratch, and the others phase by
#: phase from the loaded edges of the sample before them (most of them right at once)
GUESS_STRIDE = 4

#: samples per block of the force fit: the fit's chain state, candidate points, gaps and design
#: matrices (17 x 96 per sample) exist for one block at a time, so memory stays flat in the
#: trial's length (a 512-sample block's temporaries are about 25 MB; see ``DYNAMICS_BLOCK``)
CHUNK_SAMPLES = 512


@dataclass
class _Warm:
    """What one solve pass carries from sample to sample (and block to block): the last
    sample's passive set and its solution (the smoothing prior)."""

    passive: NDArray[np.bool_]
    prev: FloatArray | None = None
    count: int = 0  # samples solved before this block


def _solve_pass(A_w: FloatArray, r_w: FloatArray, ridge: FloatArray, keep: NDArray[np.bool_],
                smooth: float | None, t_s: FloatArray, order: range, warm: _Warm) -> FloatArray:
    """NNLS at each sample in ``order`` of ``[A_w; diag(ridge)] lam = [r_w; 0]`` over the
    columns ``keep`` (one block of samples: arrays (n, ...)); with ``smooth``, extra rows
    ``smooth (lam - lam_prev)`` pull each sample toward the one solved before it. ``warm`` is
    updated in place so that the next block continues where this one ends. Without
    ``smooth`` the samples are independent and the block is solved at once
    (:func:`_solve_block`)."""
    if smooth is None:
        return _solve_block(A_w, r_w, ridge, keep, t_s, warm)
    n, d, k = A_w.shape
    lam = np.zeros((n, k))
    for i in order:
        cols = np.flatnonzero(keep[i])
        if len(cols) == 0:
            warm.prev = lam[i]
            continue
        Ad = A_w[i][:, cols]
        diag2 = ridge[i, cols] ** 2
        c = Ad.T @ r_w[i]
        prior = None
        if smooth is not None:
            diag2 = diag2 + smooth**2
            if warm.prev is not None:
                prior = smooth**2 * warm.prev[cols]
                c = c + prior
        sol, pas = solve_sample(Ad, r_w[i], diag2, c, warm.passive[cols], prior, float(t_s[i]))
        lam[i, cols] = sol
        warm.passive[:] = False
        warm.passive[cols] = pas
        warm.prev = lam[i]
    return lam


def _solve_block(A_w: FloatArray, r_w: FloatArray, ridge: FloatArray, keep: NDArray[np.bool_],
                 t_s: FloatArray, warm: _Warm) -> FloatArray:
    """The unsmoothed fit of one block of independent samples (arrays (n, ...) as in
    :func:`_solve_pass`), through the dual (:func:`~.dual_nnls.scaled_dual_nnls`) in
    :data:`GUESS_STRIDE` batches: every ``GUESS_STRIDE``-th sample of the trial from scratch,
    then each following phase at once with the loaded edges of the sample before it as the
    guess (``warm.passive`` for the block's first). A sample whose Newton iteration does not
    settle is solved alone (:func:`_solve_sample`). Each sample's result depends on the trial,
    not on where the blocks fall."""
    n, k = ridge.shape
    lam = np.zeros((n, k))
    phase = (warm.count + np.arange(n)) % GUESS_STRIDE
    order = np.argsort(phase, kind="stable")  # phase by phase, each phase contiguous
    scaled = A_w[order]
    scaled /= ridge[order][:, None, :]  # the ridge scaled out (see scaled_dual_nnls)
    starts = np.searchsorted(phase[order], np.arange(GUESS_STRIDE + 1))
    work = np.empty((int(np.diff(starts).max()),) + A_w.shape[1:])
    for ph in range(GUESS_STRIDE):
        idx = order[starts[ph]:starts[ph + 1]]
        if len(idx) == 0:
            continue
        guess = None
        if ph > 0:
            before = lam[np.maximum(idx - 1, 0)] > 0
            guess = np.where((idx == 0)[:, None], warm.passive[None, :], before)
        sol = scaled_dual_nnls(scaled[starts[ph]:starts[ph + 1]], r_w[idx], None, keep[idx], guess, work=work)
        lam[idx] = sol.x / ridge[idx]
        for i in idx[~sol.converged]:
            cols = np.flatnonzero(keep[i])
            if len(cols):
                Ad = A_w[i][:, cols]
                lam[i, cols], _ = solve_sample(Ad, r_w[i], ridge[i, cols] ** 2, Ad.T @ r_w[i],
                                               np.zeros(len(cols), bool), None, float(t_s[i]))
    warm.passive = lam[-1] > 0
    warm.count += n
    return lam


def _design(model: ChainModel, st: ChainState, pts: FloatArray, gens: FloatArray) -> FloatArray:
    """Design matrix (n, 6+J, L*P*G): generalised force of each friction-cone edge at each
    candidate point ``pts`` (n, L, P, 3) of the samples of ``st``, ``e' Jv`` of each edge ``e``
    and point Jacobian ``Jv`` without forming ``Jv``: ``e`` on the base's translation rows,
    ``r_b x e`` on its rotation rows (``r_b`` from the base origin), ``(e x z_k) . (x - p_k)``
    on joint ``k``'s row for the points on links it moves."""
    n, L, P, _ = pts.shape
    G, J = len(gens), model.n_joints
    x = pts.reshape(n, L * P, 3)
    p, z = st.p_world_link, st.z_world_joint
    out = np.empty((n, model.n_dof, L * P, G))
    out[:, 0:3] = gens.T[None, :, None, :]
    out[:, 3:6] = np.moveaxis(cross3((x - p[:, None, 0])[:, :, None, :], gens), 3, 1)
    ez = cross3(gens[None, None], z[:, 1:, None, :])  # (n, J, G, 3)
    at_joint = np.matmul(ez, np.swapaxes(x, 1, 2)[:, None]) - np.matmul(ez, p[:, 1:, :, None])  # (n, J, G, L*P)
    moved = np.repeat(np.arange(L), P)[None, :] >= np.arange(1, J + 1)[:, None]  # (J, L*P)
    out[:, 6:] = np.swapaxes(at_joint * moved[None, :, None, :], 2, 3)
    design: FloatArray = out.reshape(n, model.n_dof, L * P * G)
    return design


def _blocks(n: int, reverse: bool) -> list[slice]:
    """Consecutive blocks of :data:`CHUNK_SAMPLES` covering ``range(n)``, last first if ``reverse``."""
    out = [slice(a, min(a + CHUNK_SAMPLES, n)) for a in range(0, n, CHUNK_SAMPLES)]
    return out[::-1] if reverse else out


class _Problem(NamedTuple):
    """What every block of one trial's fit shares: the chain along the motion, the friction
    pyramid's edges (G, 3), the residual (N, 6+J), its row weights (6+J,) and times (N,) s,
    the fit's settings and the ridge's force scale ``f0`` (N)."""

    model: ChainModel
    prep: Prepared
    gens: FloatArray
    r: FloatArray
    w: FloatArray
    t_s: FloatArray
    config: IsolationConfig
    f0: float


class _BlockDesign(NamedTuple):
    """One block's share of the fit: its samples ``rows``, design (n, 6+J, K), gaps (n, L),
    ridge (n, K) and the edges the fit may load (n, K)."""

    rows: slice
    A: FloatArray
    gap: FloatArray
    ridge: FloatArray
    keep: NDArray[np.bool_]


def _block_design(prob: _Problem, rows: slice) -> _BlockDesign:
    """The candidate points, gaps, ridge and design of the samples ``rows``."""
    cfg = prob.config
    st = prob.prep.state_rows(rows)
    pts = shell_points(prob.model, st, cfg)
    PG = pts.shape[2] * len(prob.gens)
    gap = link_gaps(pts, cfg.fit_ground_plane)
    if cfg.gap_scale_m is None:
        ridge = np.full(gap.shape, 1.0 / prob.f0)
    else:
        ridge = (1.0 + (gap / cfg.gap_scale_m) ** 2 * 9.0) / prob.f0  # tenfold at gap_scale_m
    if cfg.gap_scale_m is None or cfg.drop_gap_factor is None:
        keep = np.ones((len(gap), gap.shape[1] * PG), bool)
    else:  # links far above the ground would take no load anyway: leave them out
        keep = np.repeat(gap <= cfg.drop_gap_factor * cfg.gap_scale_m, PG, axis=1)
    if cfg.junction_margin_m is not None and is_round_shell(prob.model):  # see ``junction``
        keep = keep & np.repeat(junction_keep(pts, gap, cfg.junction_margin_m).reshape(len(gap), -1), len(prob.gens), 1)
    return _BlockDesign(rows, _design(prob.model, st, pts, prob.gens), gap, np.repeat(ridge, PG, axis=1), keep)


def _blocks_of(prob: _Problem, reverse: bool) -> Iterator[_BlockDesign]:
    """The blocks of :data:`CHUNK_SAMPLES` samples of the fit, each designed when reached."""
    for rows in _blocks(len(prob.r), reverse):
        yield _block_design(prob, rows)


class _Forces(NamedTuple):
    """The fit's per-sample outputs: normal force (N, L), force (N, L, 3) per link, gap (N, L),
    weighted RMS misfit (N,)."""

    fn: FloatArray
    f_world: FloatArray
    gap: FloatArray
    misfit: FloatArray

    @classmethod
    def empty(cls, n: int, L: int) -> _Forces:
        return cls(np.zeros((n, L)), np.zeros((n, L, 3)), np.zeros((n, L)), np.zeros(n))

    def put(self, prob: _Problem, blk: _BlockDesign, lam: FloatArray) -> None:
        """Store the outputs of block ``blk`` from its edge weights ``lam`` (n, K)."""
        n, L = blk.gap.shape
        lam5 = lam.reshape(n, L, -1, len(prob.gens))
        self.fn[blk.rows] = lam5.sum(axis=(2, 3))
        self.f_world[blk.rows] = np.einsum("nlpg,gi->nli", lam5, prob.gens)
        self.gap[blk.rows] = blk.gap
        self.misfit[blk.rows] = _block_misfit(blk.A, lam, prob.r[blk.rows], prob.w)


def _solve_all(prob: _Problem, blk: _BlockDesign, smooth: float | None, reverse: bool, warm: _Warm) -> FloatArray:
    """The edge weights (n, K) of one block, continuing the pass's warm start ``warm``."""
    rows, w = blk.rows, prob.w
    m = rows.stop - rows.start
    order = range(m - 1, -1, -1) if reverse else range(m)
    return _solve_pass(blk.A * w[None, :, None], prob.r[rows] * w, blk.ridge, blk.keep, smooth, prob.t_s[rows],
                       order, warm)


def _smoothed_pass(prob: _Problem, smooth: float, reverse: bool) -> FloatArray:
    """One pass of the smoothed fit over the whole trial, block by block (forward, or backward
    if ``reverse``): the edge weights (N, K)."""
    n, k = len(prob.r), len(prob.gens) * prob.config.points_per_link * prob.model.n_links
    lam = np.zeros((n, k))
    warm = _Warm(np.zeros(k, bool))
    for blk in _blocks_of(prob, reverse):
        lam[blk.rows] = _solve_all(prob, blk, smooth, reverse, warm)
    return lam


def _block_misfit(A: FloatArray, lam: FloatArray, r: FloatArray, w: FloatArray) -> FloatArray:
    """Weighted RMS misfit (n,) of edge weights ``lam`` (n, K) under design ``A`` (n, D, K)."""
    out: FloatArray = np.sqrt(np.mean((np.matmul(A, lam[:, :, None])[:, :, 0] - r) ** 2 * w**2, axis=1))
    return out


def isolate(model: ChainModel, prep: Prepared, residual: Residual,
            config: IsolationConfig | None = None) -> ForceEstimate:
    """Fit non-negative friction-cone forces at the candidate points, sample by sample, block by
    block of :data:`CHUNK_SAMPLES` (each block's chain state, candidate points, gaps and design
    made when it is reached and dropped after it: memory flat in the trial's length; only the
    per-sample forces, gaps and misfits are kept)."""
    cfg = config or IsolationConfig()
    sigma = noise_floor(residual.r, cfg.noise_floor_fraction)
    f0 = cfg.prior_force_fraction * model.total_mass_kg * abs(G_WORLD_MPS2[2])
    prob = _Problem(model, prep, _generators(cfg.mu), residual.r, 1.0 / sigma, residual.t_s, cfg, f0)
    out = _Forces.empty(len(residual.r), model.n_links)
    if cfg.smooth_force_n is None:
        warm = _Warm(np.zeros(len(prob.gens) * cfg.points_per_link * model.n_links, bool))
        for blk in _blocks_of(prob, False):
            out.put(prob, blk, _solve_all(prob, blk, None, False, warm))
    else:
        # forward and backward passes, each pulled toward its previous solution; their mean
        # is a zero-lag smoother that keeps a load on the link that carried it
        pull = 1.0 / cfg.smooth_force_n
        lam = 0.5 * (_smoothed_pass(prob, pull, False) + _smoothed_pass(prob, pull, True))
        for blk in _blocks_of(prob, False):
            out.put(prob, blk, lam[blk.rows])
    return ForceEstimate(residual.t_s, out.fn, out.f_world, out.gap, sigma, out.misfit, residual.method)
