"""Stance phases scored as gait analysis counts them (reads contact truth: scoring only).

Force-plate practice: a link is in stance while its normal force is above a fraction of the
robot's weight (1 %, 2 % and 5 % are reported); gaps under 30 ms are merged and episodes
under 100 ms dropped, so that a bounce or a one-sample flicker of the simulator's contact is
neither a stance phase nor a swing. The same rule cleans the estimate's state (it is the
definition of a stance phase, not a tuned constant). Onsets and lift-offs are matched one to
one, nearest first, within a tolerance given in ms or as a fraction of the gait period.

The still start: a straight robot at rest has every link down; :func:`still_start_liftoff`
measures how late the estimate sees each link leave the ground when the gait begins.

Where the onsets are missed (:func:`onset_misses`): each onset left unmatched is put in one
class, timing (an estimated onset of the same link within twice the tolerance), split or
spurious (the estimate's extra episodes), merged or missed (the truth's episodes the estimate
did not see), so a fix can go after the class that dominates; :func:`definition_ceiling`
scores the truth at one weight fraction against the truth at the others (how far the stance
definition itself moves the onsets).

The raw per-sample scores (truth flags as the simulator sets them) stay in :mod:`score`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cobra_twin.contract import GRAVITY_MPS2
from cobra_twin.errors import ContactError
from cobra_twin.estimation.contacts.events import remove_short
from cobra_twin.estimation.contacts.score import ContactTruth, match_onsets

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: stance thresholds reported, as fractions of the robot's weight
WEIGHT_FRACTIONS = (0.01, 0.02, 0.05)
#: onset / lift-off tolerances reported in ms, and as fractions of the gait period
TOLERANCES_MS = (50.0, 100.0)
TOLERANCE_PERIOD_FRACTIONS = (0.05,)
#: the still start's lift-off target (issue 12)
LIFTOFF_TARGET_S = 0.1


@dataclass(frozen=True)
class StanceRule:
    """Stance = force above ``weight_fraction`` of the weight; gaps < ``merge_gap_s`` merged,
    then episodes < ``min_episode_s`` dropped."""

    weight_fraction: float = 0.02
    merge_gap_s: float = 0.030
    min_episode_s: float = 0.100

    def __post_init__(self) -> None:
        if not (0 < self.weight_fraction < 1 and self.merge_gap_s >= 0 and self.min_episode_s >= 0):
            raise ContactError(f"stance rule needs 0 < weight_fraction < 1 and non-negative durations; got {self}")


def clean_phases(state: BoolArray, t_s: FloatArray, rule: StanceRule) -> BoolArray:
    """Gaps shorter than the rule's merge gap filled, then episodes shorter than its minimum
    dropped (episodes running into either end of the log are kept whole)."""
    return remove_short(state, t_s, rule.min_episode_s, rule.merge_gap_s)


def stance_from_force(fn_n: FloatArray, t_s: FloatArray, weight_n: float, rule: StanceRule) -> BoolArray:
    """Stance (N, L) from normal forces (N, L), N, at their own stamps ``t_s`` (N,)."""
    if weight_n <= 0:
        raise ContactError(f"robot weight {weight_n} N must be positive")
    return clean_phases(fn_n > rule.weight_fraction * weight_n, t_s, rule)


def nearest(t_from: FloatArray, t_to: FloatArray) -> NDArray[np.int64]:
    """Index into ``t_from`` (sorted) of the sample nearest each of ``t_to``."""
    idx = np.clip(np.searchsorted(t_from, t_to), 1, len(t_from) - 1)
    out: NDArray[np.int64] = np.where(np.abs(t_from[idx - 1] - t_to) <= np.abs(t_from[idx] - t_to), idx - 1, idx)
    return out


def edges(state: BoolArray, t_s: FloatArray, rising: bool) -> list[FloatArray]:
    """Per link (L arrays): times of the first sample after each rise (onset) or fall."""
    out = []
    for j in range(state.shape[1]):
        d = np.diff(state[:, j].astype(np.int8))
        out.append(t_s[np.flatnonzero(d > 0 if rising else d < 0) + 1])
    return out


def _f1(tp: float, fp: float, fn: float) -> float:
    return 1.0 if tp + fp + fn == 0 else 2.0 * tp / (2.0 * tp + fp + fn)


def event_f1(true: list[FloatArray], est: list[FloatArray], tol_s: float) -> tuple[float, int, int, int]:
    """(F1, matched, n_true, n_est) of per-link events matched one to one within ``tol_s``."""
    matched = sum(len(match_onsets(a, b, tol_s)) for a, b in zip(true, est, strict=True))
    n_true, n_est = sum(len(a) for a in true), sum(len(b) for b in est)
    return _f1(matched, n_est - matched, n_true - matched), matched, n_true, n_est


@dataclass(frozen=True)
class StanceScore:
    """One trial's stance figures at one weight fraction (see module doc).

    ``onset_f1`` / ``liftoff_f1``: tolerance label (``50ms``, ``5pct``) -> F1.
    """

    weight_fraction: float
    state_f1: float
    state_f1_per_link: tuple[float, ...]
    onset_f1: dict[str, float]
    liftoff_f1: dict[str, float]
    n_onsets_true: int
    n_onsets_est: int
    duty_true: float
    duty_est: float
    duty_error: float

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def tolerances(period_s: float | None) -> dict[str, float]:
    """Label -> tolerance in s: the fixed ms ones, and the period fractions when the period is known."""
    out = {f"{ms:g}ms": ms / 1000.0 for ms in TOLERANCES_MS}
    if period_s:
        out.update({f"{100 * f:g}pct": f * period_s for f in TOLERANCE_PERIOD_FRACTIONS})
    return out


def score_phases(est_state: BoolArray, true_state: BoolArray, t_s: FloatArray, period_s: float | None,
                 weight_fraction: float) -> StanceScore:
    """Stance figures of an estimated state against a true stance, both (N, L) at ``t_s``."""
    if est_state.shape != true_state.shape:
        raise ContactError(f"estimate {est_state.shape} and truth {true_state.shape} differ in shape")
    tp = (true_state & est_state).sum(axis=0)
    fp = (~true_state & est_state).sum(axis=0)
    fn = (true_state & ~est_state).sum(axis=0)
    per_link = tuple(_f1(int(a), int(b), int(c)) for a, b, c in zip(tp, fp, fn, strict=True))
    on_t, on_e = edges(true_state, t_s, True), edges(est_state, t_s, True)
    off_t, off_e = edges(true_state, t_s, False), edges(est_state, t_s, False)
    tols = tolerances(period_s)
    onset = {k: event_f1(on_t, on_e, v)[0] for k, v in tols.items()}
    lift = {k: event_f1(off_t, off_e, v)[0] for k, v in tols.items()}
    d_t, d_e = float(true_state.mean()), float(est_state.mean())
    return StanceScore(weight_fraction, _f1(int(tp.sum()), int(fp.sum()), int(fn.sum())), per_link, onset, lift,
                       sum(len(a) for a in on_t), sum(len(b) for b in on_e), d_t, d_e, abs(d_e - d_t))


def true_stance(truth: ContactTruth, t_s: FloatArray, weight_n: float, rule: StanceRule) -> BoolArray:
    """Truth stance by ``rule`` at the truth's own rate, then taken at the stamps ``t_s``."""
    return stance_from_force(truth.forces_whole(), truth.t_s, weight_n, rule)[nearest(truth.t_s, t_s)]


def score_stance(est_state: BoolArray, t_s: FloatArray, truth: ContactTruth, total_mass_kg: float,
                 period_s: float | None, *, t_from_s: float = 0.0,
                 fractions: tuple[float, ...] = WEIGHT_FRACTIONS) -> list[StanceScore]:
    """Stance figures (one per weight fraction) of an estimate (N, L) at ``t_s``, on the samples
    from ``t_from_s``; the estimate's phases cleaned by the same merge/drop rule."""
    weight = total_mass_kg * GRAVITY_MPS2
    sel = t_s >= t_from_s
    out = []
    for f in fractions:
        rule = StanceRule(weight_fraction=f)
        est = clean_phases(est_state, t_s, rule)[sel]
        out.append(score_phases(est, true_stance(truth, t_s, weight, rule)[sel], t_s[sel], period_s, f))
    return out


@dataclass(frozen=True)
class LiftoffScore:
    """Lift-off at the end of the still start (estimate minus truth, s; NaN: missed).

    ``first_error_s``: of the body's first lift-off (the earliest link to leave the ground
    after the still start, estimate against truth); ``error_s``: per link the truth lifts;
    ``down_fraction``: share of the still start's second half the estimate had each link down.
    """

    first_error_s: float
    error_s: tuple[float, ...]
    down_fraction: float
    median_abs_error_s: float
    within_target: float

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def still_start_liftoff(est_state: BoolArray, t_s: FloatArray, truth: ContactTruth, total_mass_kg: float,
                        still_s: float, rule: StanceRule | None = None) -> LiftoffScore:
    """How late (estimate minus truth, s) the lift-offs after the still start are seen.

    A link's true lift-off is the first fall of its true stance after ``still_s / 2``; the
    estimate's, its first fall after ``still_s / 2`` (NaN if it never falls, or was not down).
    """
    rule = rule or StanceRule()
    true = true_stance(truth, t_s, total_mass_kg * GRAVITY_MPS2, rule)
    est = clean_phases(est_state, t_s, rule)
    half = t_s >= 0.5 * still_s
    still = half & (t_s < still_s)
    errs: list[float] = []
    firsts_t: list[float] = []
    firsts_e: list[float] = []
    for j in range(true.shape[1]):
        t_true = _first_fall(true[:, j], t_s, half)
        t_est = _first_fall(est[:, j], t_s, half)
        if t_est is not None:
            firsts_e.append(t_est)
        if t_true is None:
            continue
        firsts_t.append(t_true)
        errs.append(float("nan") if t_est is None else t_est - t_true)
    e = np.abs(np.array(errs))
    first = min(firsts_e) - min(firsts_t) if firsts_e and firsts_t else float("nan")
    return LiftoffScore(
        float(first), tuple(errs), float(est[still].mean()) if still.any() else float("nan"),
        float(np.median(np.where(np.isfinite(e), e, np.inf))) if e.size else float("nan"),
        float(np.mean(np.isfinite(e) & (e <= LIFTOFF_TARGET_S))) if e.size else float("nan"))


def _first_fall(col: BoolArray, t_s: FloatArray, after: BoolArray) -> float | None:
    """Time of the first fall of ``col`` within ``after`` (it must be down where ``after`` begins)."""
    idx = np.flatnonzero(after)
    if idx.size == 0 or not col[idx[0]]:
        return None
    falls = np.flatnonzero(~col[idx])
    return None if falls.size == 0 else float(t_s[idx[falls[0]]])


@dataclass(frozen=True)
class OnsetMisses:
    """Where one trial's onsets are missed (counts over links; see :func:`onset_misses`).

    ``matched``: onsets matched one to one within the tolerance; ``timing``: pairs left over,
    one true and one estimated onset of the same link, matched within twice the tolerance.
    Of the estimated onsets still left: ``split`` (a short estimated swing inside one true
    stance: the truth is in stance from the estimate's lift-off to this onset),
    ``spurious_stance`` (an estimated episode more than half in true swing), ``other_est``.
    Of the true onsets still left: ``merged`` (the estimate stayed in stance through the
    true swing before it), ``missed`` (the estimate in swing through the whole true episode;
    ``missed_durations_s`` their lengths), ``other_true``. ``true_short_swings``: true swings
    shorter than ``short_swing_s`` (a tenth of the period), which the truth's clean-up (gaps
    < 30 ms merged) leaves.
    """

    n_true: int
    n_est: int
    matched: int
    timing: int
    split: int
    spurious_stance: int
    other_est: int
    merged: int
    missed: int
    other_true: int
    missed_durations_s: tuple[float, ...]
    true_short_swings: int
    short_swing_s: float

    def to_dict(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def _bounds(col: BoolArray) -> list[tuple[int, int]]:
    """Stance episodes of one link as [start, end) sample ranges (ends of the log included)."""
    d = np.diff(col.astype(np.int8))
    starts = np.flatnonzero(d > 0) + 1
    ends = np.flatnonzero(d < 0) + 1
    if col.size and col[0]:
        starts = np.r_[0, starts]
    if col.size and col[-1]:
        ends = np.r_[ends, col.size]
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def _left(times: FloatArray, used: list[float]) -> FloatArray:
    return np.array([x for x in times if x not in set(used)])


def _classify_true(i: int, eps: list[tuple[int, int]], est: BoolArray) -> str:
    """Class of an unmatched true onset at sample ``i`` of one link (see :class:`OnsetMisses`)."""
    before = [b for _, b in eps if b <= i]
    swing_from = before[-1] if before else 0
    if est[swing_from:i].all() and est[i]:
        return "merged"
    end = next(b for a, b in eps if a == i)
    return "missed" if not est[i:end].any() else "other_true"


def _classify_est(i: int, eps: list[tuple[int, int]], true: BoolArray) -> str:
    """Class of an unmatched estimated onset at sample ``i`` of one link."""
    before = [b for _, b in eps if b <= i]
    if before and true[before[-1]:i + 1].all():
        return "split"
    end = next(b for a, b in eps if a == i)
    return "spurious_stance" if true[i:end].mean() < 0.5 else "other_est"


def onset_misses(est: BoolArray, true: BoolArray, t_s: FloatArray, tol_s: float,
                 period_s: float | None = None) -> OnsetMisses:
    """Classify the onsets of an estimated stance (N, L) against a true one (N, L) at ``t_s``
    (both already cleaned, see :func:`clean_phases`) with the tolerance ``tol_s``."""
    counts = dict.fromkeys(("matched", "timing", "split", "spurious_stance", "other_est", "merged", "missed",
                            "other_true"), 0)
    durations: list[float] = []
    short = 0.1 * period_s if period_s else 0.3
    n_short = 0
    for j in range(true.shape[1]):
        on_t, on_e = edges(true[:, j:j + 1], t_s, True)[0], edges(est[:, j:j + 1], t_s, True)[0]
        first = match_onsets(on_t, on_e, tol_s)
        left_t, left_e = _left(on_t, [a for a, _ in first]), _left(on_e, [b for _, b in first])
        second = match_onsets(left_t, left_e, 2.0 * tol_s)
        counts["matched"] += len(first)
        counts["timing"] += len(second)
        eps_t, eps_e = _bounds(true[:, j]), _bounds(est[:, j])
        for x in _left(left_t, [a for a, _ in second]):
            i = int(np.searchsorted(t_s, x))
            kind = _classify_true(i, eps_t, est[:, j])
            counts[kind] += 1
            if kind == "missed":
                end = next(b for a, b in eps_t if a == i)
                durations.append(float(t_s[end - 1] - t_s[i]))
        for x in _left(left_e, [b for _, b in second]):
            counts[_classify_est(int(np.searchsorted(t_s, x)), eps_e, true[:, j])] += 1
        gaps = [t_s[b[0]] - t_s[a[1]] for a, b in zip(eps_t[:-1], eps_t[1:], strict=True)]
        n_short += int(np.sum(np.array(gaps) < short)) if gaps else 0
    n_true = sum(len(x) for x in edges(true, t_s, True))
    n_est = sum(len(x) for x in edges(est, t_s, True))
    return OnsetMisses(n_true, n_est, counts["matched"], counts["timing"], counts["split"],
                       counts["spurious_stance"], counts["other_est"], counts["merged"], counts["missed"],
                       counts["other_true"], tuple(durations), n_short, float(short))


def definition_ceiling(truth: ContactTruth, t_s: FloatArray, total_mass_kg: float, period_s: float | None, *,
                       reference: float = 0.01, others: tuple[float, ...] = (0.02, 0.05), t_from_s: float = 0.0
                       ) -> dict[str, float]:
    """Onset F1 of the truth's stance at ``reference`` of the weight scored against the truth at
    each of ``others`` (label ``<pct>pct_<tol>``, e.g. ``2pct_5pct``), at the stamps ``t_s``
    from ``t_from_s``: 1 where the stance definition does not move the onsets.

    With the period known, also ``short_swings_filled_<tol>``: onset F1 of the truth at 2 %
    with its swings shorter than a tenth of the period filled, against itself: the most an
    estimate that never sees those brief lifts can reach."""
    weight = total_mass_kg * GRAVITY_MPS2
    sel = t_s >= t_from_s
    ref = edges(true_stance(truth, t_s, weight, StanceRule(reference))[sel], t_s[sel], True)
    out = {}
    for f in others:
        other = edges(true_stance(truth, t_s, weight, StanceRule(f))[sel], t_s[sel], True)
        for label, tol in tolerances(period_s).items():
            out[f"{round(100 * f)}pct_{label}"] = event_f1(other, ref, tol)[0]
    if period_s:
        rule = StanceRule()
        true = true_stance(truth, t_s, weight, rule)[sel]
        filled = remove_short(true, t_s[sel], rule.min_episode_s, 0.1 * period_s)
        on_true, on_filled = edges(true, t_s[sel], True), edges(filled, t_s[sel], True)
        for label, tol in tolerances(period_s).items():
            out[f"short_swings_filled_{label}"] = event_f1(on_true, on_filled, tol)[0]
    return out


def diagnose_onsets(est_state: BoolArray, t_s: FloatArray, truth: ContactTruth, total_mass_kg: float,
                    period_s: float, *, t_from_s: float = 0.0, weight_fraction: float = 0.02,
                    period_fraction: float = TOLERANCE_PERIOD_FRACTIONS[0]) -> OnsetMisses:
    """:func:`onset_misses` of an estimate (N, L) at ``t_s`` against the truth's stance at
    ``weight_fraction`` of the weight, both cleaned by the stance rule, from ``t_from_s``, with
    the tolerance ``period_fraction`` of the gait period."""
    rule = StanceRule(weight_fraction=weight_fraction)
    sel = t_s >= t_from_s
    est = clean_phases(est_state, t_s, rule)[sel]
    true = true_stance(truth, t_s, total_mass_kg * GRAVITY_MPS2, rule)[sel]
    return onset_misses(est, true, t_s[sel], period_fraction * period_s, period_s)
