"""Rauch-Tung-Striebel smoothing of the error-state EKF's output, as a backward adjoint sweep.

A forward filter's state at an instant knows only the measurements before it: between two VO
frames it is the IMU's prediction, which drifts from the truth until the next update pulls it
back (on EuRoC V1_02 the prediction over one 50 ms frame interval is off by 0.1-0.2 mm, while
stereo VO's increments are good to a few hundredths of a millimetre). A camera frame stamped on
an IMU sample is updated just *after* the sample (the camera-IMU offset moves its stamp by a
few microseconds), so the filter's pose at the frame's own instant is that prediction, not the
VO-corrected pose. For offline analysis every pose can use every measurement: this module runs
the fixed-interval RTS smoother backwards over a tape of what the forward pass did.

The sweep carries the adjoint ``mu`` (n,) of the error state, with the smoothed correction of
the filtered state ``delta_k = P_k mu_k`` (Bryson-Frazier form of RTS):

- propagation ``x_{k+1} = F_k x_k + w_k``: ``mu_k = F_k^T mu_{k+1}`` (process noise enters only
  through ``P_k``);
- an accepted update (residual ``y``, Jacobian ``H``, innovation covariance ``S``, prior
  ``P^-``): ``mu^- = mu^+ + H^T S^-1 (y - H P^- mu^+)``;
- a deterministic map ``x' = J x`` (the injection reset, the cloning of a pose): ``mu = J^T mu'``.

The cost is bounded: one 9 x n covariance slice per recorded state (float32: the corrections
need no more) and the three 3 x 3 blocks of ``F`` per IMU step are kept (about 1 kB per state
with a clone), and the sweep is a few 3-vector products per step (on a 20 s COBRA trial at
200 Hz: +0.08 s of CPU on 1.0 s of estimate). Only position, velocity and attitude are smoothed; the biases and
the reported sigmas stay the forward filter's (the sigmas are then upper bounds).

The tape grows with the log (0.24 MB per second of a 200 Hz COBRA log: 72 MB for 5 minutes),
so it is held in memory only up to :data:`TAPE_WINDOW_BYTES`: each full window goes to an
anonymous temporary file (a :class:`~cobra_twin.spool.Spool`'s; packed into a few flat arrays
by :mod:`~cobra_twin.estimation.tape_window` and pickled: exact to the bit, every array read
back in its own memory layout), and
the backward sweep, which visits the tape newest first, reads the windows back one at a time
(newest first). The estimate's memory is then flat in the trial's length, for about 0.1 s of
CPU per window to pack and read back (one window per ~68 s of log past the first), plus the
file write, whose system time varied from 5 to 300 ms per window on the shared test machine;
where no temporary file can be made the tape stays in memory whole (its windows packed, as
the spool holds them then).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from cobra_twin.estimation import so3, tape_window
from cobra_twin.estimation.measurements import BA_, BG_, CP_, CTH_, N_ERR, P_, TH_, V_
from cobra_twin.spool import Spool

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]
N_SMOOTHED = 9  # p, v, theta: the rows of P kept per recorded state
#: bytes of tape arrays held in memory before a window of them goes to the temporary file
#: (16 MB: about 68 s of a 200 Hz log with VO at 15 Hz). Spilling costs CPU (on the 300 s
#: rigid trial, when both its filter passes taped and windows were pickled op by op, the filter
#: took 9.1 s with these windows, 8.8 s with 4 MB ones, against 6.9-7.1 s with the tape in
#: memory; now one pass tapes and its 4 windows cost 0.4 s packed and read back, plus their
#: writes), so a trial of up to a minute, the issue's, never touches the file; past it the
#: tape's memory stays at this size
TAPE_WINDOW_BYTES = 16 * 2**20


class _Steps(NamedTuple):
    """IMU steps in forward order: dt (m,), the F blocks FA = F[v, th], FR = F[v, ba] and
    dR = F[th, th]^T (m, 3, 3: the step's attitude increment, as the sweep applies it); the
    recorder row of the state after each step (-1: not recorded) and, for those, P[:9]."""

    dt: F64
    FA: F64
    FR: F64
    dR: F64
    rec: I64
    P_rows: NDArray[np.float32] | None  # (r, 9, n) of the r recorded states, in order


class _Update(NamedTuple):
    y: F64
    H: F64
    S: F64
    HP: F64  # H P^- (m, n)
    G_th: F64 | None  # (3, 3) reset Jacobian block of the attitude (None: identity)
    G_clone: F64 | None


class _Clone(NamedTuple):
    n_before: int


class _Record(NamedTuple):
    row: int
    P_rows: NDArray[np.float32]  # (9, n)


_Op = _Steps | _Update | _Clone | _Record
_OP_CLASSES = (_Steps, _Update, _Clone, _Record)  # the kinds of op a packed window holds


class SmootherTape:
    """What the forward pass did, in order; :meth:`corrections` runs the backward sweep.

    ``window_bytes``: arrays held in memory before the ops so far go to the temporary file as one
    window (None: :data:`TAPE_WINDOW_BYTES` as it is when the tape is made; the results do not
    depend on it).
    """

    def __init__(self, window_bytes: int | None = None) -> None:
        self.ops: list[_Op] = []  # the newest window, in memory
        self.window_bytes = TAPE_WINDOW_BYTES if window_bytes is None else window_bytes
        self._held = 0  # bytes of the arrays in ``ops``
        self._spool: Spool | None = None  # made at the first spill
        self._windows: list[int] = []  # the spilled windows' keys in the spool, oldest first

    def step(self, dt: float, FA: F64, FR: F64, dRT: F64) -> None:
        """One IMU step (or part of one, up to a measurement) not followed by a record."""
        self._add(_Steps(np.array([dt]), FA[None].copy(), FR[None].copy(), dRT[None].copy().transpose(0, 2, 1),
                         np.array([-1], np.int64), None))

    def steps(self, dt: F64, FA: F64, FR: F64, dRT: F64, rec: I64, P: F64) -> None:
        """A block of whole IMU steps; ``P`` (m, n, n) after each, ``rec`` (m,) recorder rows or -1."""
        rows = P[rec >= 0, :N_SMOOTHED, :].astype(np.float32) if (rec >= 0).any() else None
        self._add(_Steps(dt.copy(), FA, FR, dRT.transpose(0, 2, 1), rec, rows))

    def record(self, index: int, P: F64) -> None:
        self._add(_Record(index, P[:N_SMOOTHED].astype(np.float32)))

    def update(self, y: F64, H: F64, S: F64, P_prior: F64, dx: F64) -> None:
        """An accepted update and the reset of its injection (``dx`` the injected error)."""
        g = np.eye(3) - so3.skew(0.5 * dx[TH_])
        gc = np.eye(3) - so3.skew(0.5 * dx[CTH_]) if len(dx) > N_ERR else None
        self._add(_Update(y, H, S, H @ P_prior, g, gc))

    def clone(self, n_before: int) -> None:
        self._add(_Clone(n_before))

    def _add(self, op: _Op) -> None:
        self.ops.append(op)
        self._held += sum(v.nbytes for v in op if isinstance(v, np.ndarray))
        if self._held >= self.window_bytes:
            self._spill()

    def _spill(self) -> None:
        """The ops in memory to the spool as one packed window (pickled into its temporary file;
        held in memory, packed, where no temporary file can be made)."""
        if self._spool is None:
            self._spool = Spool("cobra-twin-smoother-", in_memory_fallback=True)
        self._windows.append(self._spool.dump(tape_window.pack(self.ops, _OP_CLASSES)))
        self.ops, self._held = [], 0

    def _newest_first(self) -> Iterator[_Op]:
        """Every op, newest first: the window in memory, then the spilled ones read back in turn;
        the spool is closed (its file gone) at the end.

        A window read back keeps each array's values and, for a C- or F-ordered one, its layout
        (which decides the summation order of a product): the F blocks are kept as such, ``dR``
        as the C-ordered array of a block or, for a single step, its F-ordered transpose (both
        the strides the sweep's products have always read)."""
        yield from reversed(self.ops)
        self.ops, self._held = [], 0
        spool = self._spool
        if spool is None:
            return
        try:
            for key in reversed(self._windows):
                window: list[_Op] = tape_window.unpack(spool.load(key), _OP_CLASSES)
                yield from reversed(window)
                del window
        finally:
            spool.close()
            self._spool, self._windows = None, []

    def corrections(self, n_records: int, n_end: int) -> F64:
        """(n_records, 9) smoothed corrections [dp m, dv m/s, dtheta rad (local)] of the recorded
        states; ``n_end`` is the error-state size at the end (the last state is its own smoothed one).
        The tape is used up by it."""
        out = np.zeros((n_records, N_SMOOTHED))
        mu = np.zeros(n_end)
        for op in self._newest_first():
            if isinstance(op, _Record):
                out[op.row] = op.P_rows @ mu
            elif isinstance(op, _Steps):
                mu = _sweep_steps(op, mu, out)
            elif isinstance(op, _Update):
                mu = _through_update(op, mu)
            else:
                mu = _through_clone(op, mu)
        return out


def _sweep_steps(op: _Steps, mu: F64, out: F64) -> F64:
    """``mu_k = F_k^T mu_{k+1}`` backwards over the steps, recording ``P mu`` where recorded."""
    mu = mu.copy()
    j = int(np.count_nonzero(op.rec >= 0))  # P_rows holds the recorded steps only
    for k in range(len(op.dt) - 1, -1, -1):
        if op.rec[k] >= 0 and op.P_rows is not None:
            j -= 1
            out[op.rec[k]] = op.P_rows[j] @ mu
        dt = op.dt[k]
        mv, mth = mu[V_].copy(), mu[TH_].copy()
        mu[V_] += dt * mu[P_]
        mu[TH_] = op.FA[k].T @ mv + op.dR[k] @ mth
        mu[BA_] += op.FR[k].T @ mv
        mu[BG_] -= dt * mth
    return mu


def _through_update(op: _Update, mu: F64) -> F64:
    mu = mu.copy()
    if op.G_th is not None:  # P^+ = G P G^T: mu before the reset is G^T mu
        mu[TH_] = op.G_th.T @ mu[TH_]
    if op.G_clone is not None:
        mu[CTH_] = op.G_clone.T @ mu[CTH_]
    r = op.y - op.HP @ mu
    try:
        return mu + op.H.T @ np.linalg.solve(op.S, r)
    except np.linalg.LinAlgError:
        return mu


def _through_clone(op: _Clone, mu: F64) -> F64:
    """Cloning maps [x, old clone] to [x, (p, theta) of x]: ``mu_before = J^T mu``."""
    before = np.zeros(op.n_before)
    before[:N_ERR] = mu[:N_ERR]
    if len(mu) > N_ERR:
        before[P_] += mu[CP_]
        before[TH_] += mu[CTH_]
    return before


def apply_corrections(X: F64, corr: F64) -> None:
    """Add ``corr`` (N, 9) to recorded rows ``X`` (N, 21: p, v, R row-major, ba, bg) in place."""
    X[:, 0:3] += corr[:, 0:3]
    X[:, 3:6] += corr[:, 3:6]
    moved = np.flatnonzero(np.any(corr[:, 6:9] != 0.0, axis=1))
    if len(moved):
        R = X[moved, 6:15].reshape(-1, 3, 3)
        X[moved, 6:15] = np.matmul(R, so3.exp_many(corr[moved, 6:9])).reshape(-1, 9)
