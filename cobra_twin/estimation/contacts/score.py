"""Scoring contact estimates against contact truth (``/groundtruth/contacts`` or a twin run).

The only module of the contact package that reads truth. Truth arrives at the simulator's
rate; it is brought to the estimate's stamps (state: nearest truth sample; force: mean over
the estimate's sample interval) and debounced with the detector's own minimum dwell before
onsets are taken, so that a 1 ms contact flicker is not counted as a gait event.

Figures: per-link and pooled contact-state F1; onset precision/recall/F1 with a +-50 ms
tolerance (one-to-one, nearest first); median onset latency (estimate minus truth) over the
matched onsets; normal-force RMSE and correlation; duty factor error.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from collections.abc import Callable
from typing import Any, Literal, Protocol

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.detect import ContactEstimate
from cobra_twin.estimation.contacts.events import onset_times, remove_short

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

ONSET_TOLERANCE_S = 0.05
TRUTH_MIN_DWELL_S = 0.015
# a true contact episode shorter than this is a bounce rather than a stance phase of the
# gait (the paper's gaits run at 0.2-0.4 Hz); reported, not used in any score
SHORT_EPISODE_S = 0.2


#: Estimate stamps whose truth forces are averaged at a time when the forces are read by rows
#: (:class:`ForceRows`, a log's truth set aside): the truth rows under one block (some 40k rows
#: of 12 forces at 1 kHz against a 100 Hz estimate, 4 MB) are held, not the whole (M, L) forces.
FORCE_BLOCK_STAMPS = 4096
#: How a truth's forces are read (:func:`truth_from_trial`)
ForceReading = Literal["whole", "rows", "none"]


@dataclass(frozen=True)
class ForceRows:
    """Truth forces (M, L) N read by rows on demand: ``read(a, b)`` gives rows ``a:b`` (Fortran order)."""

    n_rows: int
    read: Callable[[int, int], FloatArray]


@dataclass(frozen=True)
class ContactTruth:
    """Contact truth at its own rate: t_s (M,), in_contact (M, L) bool, fn_n (M, L) N, or the
    forces' rows read on demand (:class:`ForceRows`)."""

    t_s: FloatArray
    in_contact: BoolArray
    fn_n: FloatArray | ForceRows

    def forces_whole(self) -> FloatArray:
        """fn_n (M, L) N as one array (its rows read whole where they are read on demand)."""
        return self.fn_n.read(0, self.fn_n.n_rows) if isinstance(self.fn_n, ForceRows) else self.fn_n


def truth_from_table(contacts: pd.DataFrame, n_links: int = 12, t0_ns: int | None = None) -> ContactTruth:
    """Truth from a table with contact_XX / fn_XX_n columns (SimRun.contacts or the log's
    ``groundtruth_contacts`` role): its stamps are t_ns seconds from ``t0_ns`` when given, else
    its t_s, else t_ns from its first stamp."""
    return _truth_from_columns(_TableColumns(contacts), n_links, t0_ns)


class _Columns(Protocol):
    """Columns of a truth table by name: a DataFrame's, or a trial role's read as stored."""

    names: tuple[str, ...]

    def stacked(self, names: list[str], dtype: type) -> NDArray[Any]: ...

    def force_rows(self, names: list[str], n_rows: int) -> FloatArray | ForceRows: ...


class _TableColumns:
    def __init__(self, df: pd.DataFrame) -> None:
        self.names, self._df = tuple(str(c) for c in df.columns), df

    def stacked(self, names: list[str], dtype: type) -> NDArray[Any]:
        out: NDArray[Any] = self._df[names].to_numpy(dtype)
        return out

    def force_rows(self, names: list[str], n_rows: int) -> FloatArray | ForceRows:
        forces: FloatArray = self.stacked(names, float)
        return forces


class _RoleColumns:
    def __init__(self, trial: Any, role: str) -> None:
        self.names, self._trial, self._role = trial.column_names(role), trial, role

    def stacked(self, names: list[str], dtype: type) -> NDArray[Any]:
        out: NDArray[Any] = self._trial.stacked(self._role, names, dtype)
        return out

    def force_rows(self, names: list[str], n_rows: int) -> FloatArray | ForceRows:
        def read(a: int, b: int) -> FloatArray:
            rows: FloatArray = self._trial.stacked(self._role, names, float, (a, b))
            return rows

        return ForceRows(n_rows, read)


def _truth_from_columns(cols: _Columns, n_links: int, t0_ns: int | None,
                        forces: ForceReading = "whole") -> ContactTruth:
    ids = [f"{k:02d}" for k in range(n_links)]
    state_cols, force_cols = [f"contact_{i}" for i in ids], [f"fn_{i}_n" for i in ids]
    miss = [c for c in state_cols + force_cols if c not in cols.names]
    if miss:
        raise ContactError(f"contact truth lacks columns {miss[:3]}...; expected contact_XX and fn_XX_n")
    if t0_ns is None and "t_s" in cols.names:
        t = cols.stacked(["t_s"], float)[:, 0]
    else:
        t_ns = cols.stacked(["t_ns"], np.int64)[:, 0]
        t = (t_ns - (t_ns[0] if t0_ns is None else t0_ns)) * 1e-9
        del t_ns
    state = cols.stacked(state_cols, bool)
    fn: FloatArray | ForceRows = np.zeros((len(t), 0))
    if forces == "whole":
        fn = cols.stacked(force_cols, float)
    elif forces == "rows":
        fn = cols.force_rows(force_cols, len(t))
    return ContactTruth(t, state, fn)


@dataclass(frozen=True)
class ContactScore:
    """Scores of one trial (see module doc). Latencies in s, forces in N."""

    method: str
    state_f1: float
    state_f1_per_link: tuple[float, ...]
    state_f1_link_mean: float
    onset_precision: float
    onset_recall: float
    onset_f1: float
    n_onsets_true: int
    n_onsets_est: int
    median_onset_latency_s: float
    median_abs_onset_latency_s: float
    force_rmse_n: float
    force_corr: float
    duty_true: float
    duty_est: float
    duty_error: float
    truth_short_episode_fraction: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def _f1(tp: int, fp: int, fn: int) -> float:
    return 1.0 if tp + fp + fn == 0 else 2.0 * tp / (2.0 * tp + fp + fn)


def resample_truth(truth: ContactTruth, t_s: FloatArray) -> tuple[BoolArray, FloatArray]:
    """Truth state (nearest sample) and interval-mean force at the stamps ``t_s``.

    Raises
    ------
    ContactError
        The truth or the stamps have fewer than two samples (nothing to resample between).
    """
    if len(truth.t_s) < 2 or len(t_s) < 2:
        raise ContactError(f"contact truth of {len(truth.t_s)} sample(s) cannot be resampled to {len(t_s)} "
                           "stamp(s): at least two of each are needed to score contacts")
    idx = np.clip(np.searchsorted(truth.t_s, t_s), 1, len(truth.t_s) - 1)
    nearest = np.where(np.abs(truth.t_s[idx - 1] - t_s) <= np.abs(truth.t_s[idx] - t_s), idx - 1, idx)
    state = truth.in_contact[nearest]
    half = 0.5 * np.gradient(t_s)
    lo = np.searchsorted(truth.t_s, t_s - half)
    hi = np.maximum(np.searchsorted(truth.t_s, t_s + half), lo + 1)
    hi = np.minimum(hi, len(truth.t_s))
    lo = np.minimum(lo, hi - 1)
    if isinstance(truth.fn_n, ForceRows):
        return state, blockwise_interval_means(truth.fn_n, lo, hi)
    return state, interval_means(truth.fn_n, lo, hi)


def blockwise_interval_means(x: ForceRows, lo: NDArray[np.intp], hi: NDArray[np.intp],
                             block: int = FORCE_BLOCK_STAMPS) -> FloatArray:
    """:func:`interval_means` of rows read on demand, ``block`` intervals at a time, each block
    from the rows under it only: the same figures to the last bit, as each interval's sum is
    taken over the same rows in the same layout, and an interval is summed to the end of the
    rows (its other path) exactly where it is in the whole (a block's rows reach one past its
    last interval's end unless that is the end of the rows)."""
    m = x.n_rows
    parts: list[FloatArray] = []
    for a in range(0, len(lo), block):
        b = min(a + block, len(lo))
        r0, r1 = int(lo[a:b].min()), min(int(hi[a:b].max()) + 1, m)
        parts.append(interval_means(x.read(r0, r1), lo[a:b] - r0, hi[a:b] - r0))
    if not parts:
        return np.zeros((0, 0))
    out: FloatArray = np.concatenate(parts)
    return out


def interval_means(x: FloatArray, lo: NDArray[np.intp], hi: NDArray[np.intp]) -> FloatArray:
    """Means of the rows ``x[lo[k]:hi[k]]`` (``x`` (M, L); ``0 <= lo < hi <= M``, (N,) each) -> (N, L).

    Summed directly (``np.add.reduceat`` over the interleaved bounds), with no running sum of
    the whole of ``x``: the truth arrives at up to 1 kHz, and its (M, L) cumulative sum was the
    largest array of the scoring. Intervals that end at ``M`` (reduceat takes no bound ``M``)
    are summed from their start to the end.
    """
    m = len(x)
    out = np.zeros((len(lo), x.shape[1]))
    inner = hi < m
    if inner.any():
        bounds = np.empty(2 * int(inner.sum()), np.intp)
        bounds[0::2], bounds[1::2] = lo[inner], hi[inner]
        out[inner] = np.add.reduceat(x, bounds, axis=0)[0::2]
    for k in np.flatnonzero(~inner):
        out[k] = x[lo[k]:].sum(axis=0)
    result: FloatArray = out / (hi - lo)[:, None]
    return result


def match_onsets(t_true: FloatArray, t_est: FloatArray, tol_s: float) -> list[tuple[float, float]]:
    """One-to-one matches (true, estimate) within ``tol_s``, closest pairs first."""
    pairs = sorted(
        ((abs(te - tt), i, j) for i, tt in enumerate(t_true) for j, te in enumerate(t_est) if abs(te - tt) <= tol_s)
    )
    used_t: set[int] = set()
    used_e: set[int] = set()
    out = []
    for _, i, j in pairs:
        if i not in used_t and j not in used_e:
            used_t.add(i)
            used_e.add(j)
            out.append((float(t_true[i]), float(t_est[j])))
    return out


def score_estimate(est: ContactEstimate, truth: ContactTruth, *, tol_s: float = ONSET_TOLERANCE_S,
                   t_from_s: float = 0.0) -> ContactScore:
    """Score ``est`` against ``truth`` on samples with ``t_s >= t_from_s``."""
    if truth.in_contact.shape[1] != est.state.shape[1]:
        raise ContactError(f"truth has {truth.in_contact.shape[1]} links, the estimate {est.state.shape[1]}")
    sel = est.t_s >= t_from_s
    t = est.t_s[sel]
    s_true, fn_true = resample_truth(truth, t)
    s_true = remove_short(s_true, t, TRUTH_MIN_DWELL_S)
    s_est = est.state[sel]
    tp = (s_true & s_est).sum(axis=0)
    fp = (~s_true & s_est).sum(axis=0)
    fn = (s_true & ~s_est).sum(axis=0)
    per_link = tuple(_f1(int(a), int(b), int(c)) for a, b, c in zip(tp, fp, fn, strict=True))
    on_true, on_est = onset_times(s_true, t), onset_times(s_est, t)
    matches = [m for a, b in zip(on_true, on_est, strict=True) for m in match_onsets(a, b, tol_s)]
    n_true, n_est = sum(len(a) for a in on_true), sum(len(b) for b in on_est)
    lat = np.array([e - tr for tr, e in matches])
    prec = len(matches) / n_est if n_est else 1.0
    rec = len(matches) / n_true if n_true else 1.0
    if est.forces is not None:
        f_est = est.forces.fn_n[sel]
        rmse = float(np.sqrt(np.mean((f_est - fn_true) ** 2)))
        corr = float(np.corrcoef(f_est.ravel(), fn_true.ravel())[0, 1]) if f_est.std() > 0 else float("nan")
    else:
        rmse = corr = float("nan")
    duty_t, duty_e = float(s_true.mean()), float(s_est.mean())
    return ContactScore(
        method=est.method, state_f1=_f1(int(tp.sum()), int(fp.sum()), int(fn.sum())),
        state_f1_per_link=per_link, state_f1_link_mean=float(np.mean(per_link)),
        onset_precision=prec, onset_recall=rec,
        onset_f1=0.0 if prec + rec == 0 else 2 * prec * rec / (prec + rec),
        n_onsets_true=n_true, n_onsets_est=n_est,
        median_onset_latency_s=float(np.median(lat)) if lat.size else float("nan"),
        median_abs_onset_latency_s=float(np.median(np.abs(lat))) if lat.size else float("nan"),
        force_rmse_n=rmse, force_corr=corr, duty_true=duty_t, duty_est=duty_e,
        duty_error=abs(duty_e - duty_t),
        truth_short_episode_fraction=short_episode_fraction(s_true, t),
    )


def short_episode_fraction(state: BoolArray, t_s: FloatArray, short_s: float = SHORT_EPISODE_S) -> float:
    """Fraction of the contact episodes in ``state`` (N, L) that begin and end inside the log
    and last under ``short_s``; NaN if there are none."""
    durations: list[float] = []
    for j in range(state.shape[1]):
        d = np.diff(state[:, j].astype(np.int8))
        starts, ends = np.flatnonzero(d > 0) + 1, np.flatnonzero(d < 0) + 1
        for a in starts:
            later = ends[ends > a]
            if later.size:
                durations.append(float(t_s[later[0]] - t_s[a]))
    return float(np.mean(np.array(durations) < short_s)) if durations else float("nan")


def truth_from_trial(trial: Any, n_links: int = 12, *, forces: ForceReading = "whole") -> ContactTruth:
    """Truth from a log's ``groundtruth_contacts`` role, on the clock of its joint_states
    (seconds since the first joint message, as the detector's stamps). ``forces``: ``whole``
    (``fn_n`` (M, L)), ``rows`` (``fn_n`` a :class:`ForceRows` reading the rows a resampling
    asks for, :data:`FORCE_BLOCK_STAMPS` estimate stamps at a time) or ``none`` (``fn_n`` (M, 0)).

    Only the columns the truth takes are read, straight into its arrays: from a trial
    (:meth:`~cobra_twin.ingest.Trial.stacked`) a table set aside stays aside, so neither the
    1 kHz table (26 columns, 0.12 MB per log second) nor a copy of it is held beside them; an
    object with only ``table`` (a trial-like stand-in) is read through its table."""
    t0 = int(trial.table("joint_states")["t_ns"].iloc[0])
    role = "groundtruth_contacts"
    cols: _Columns = (_RoleColumns(trial, role) if hasattr(trial, "stacked")
                      else _TableColumns(trial.table(role)))
    return _truth_from_columns(cols, n_links, t0, forces)


def score_trial(trial: Any, est: ContactEstimate, **kw: Any) -> ContactScore | None:
    """Score against a log's ``groundtruth_contacts`` role, or None when the log has none or
    too little of it to score (fewer than two truth samples, or of the estimate's)."""
    if "groundtruth_contacts" not in getattr(trial, "roles", {}):
        return None
    truth = truth_from_trial(trial, len(est.link_names), forces="rows")
    if len(truth.t_s) < 2 or np.count_nonzero(est.t_s >= kw.get("t_from_s", 0.0)) < 2:
        return None
    return score_estimate(est, truth, **kw)
