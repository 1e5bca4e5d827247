"""Scores against hand-made truth with known F1, onset matches and latency."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cobra_twin.estimation.contacts.detect import ContactEstimate
from cobra_twin.estimation.contacts.events import duty_factors, events_table
from cobra_twin.estimation.contacts.isolate import ForceEstimate
from cobra_twin.estimation.contacts.score import match_onsets, score_estimate, truth_from_table

T_TRUE = np.arange(0, 6.0, 0.001)
T_EST = np.arange(0, 6.0, 0.01)
NAMES = tuple(f"link_{k:02d}" for k in range(12))


def _truth() -> pd.DataFrame:
    fn = np.zeros((len(T_TRUE), 12))
    for k in range(12):
        for start in (0.5 + 0.1 * k, 3.0 + 0.1 * k):
            fn[(T_TRUE >= start) & (T_TRUE < start + 1.0), k] = 10.0
    cols = {"t_s": T_TRUE, **{f"fn_{k:02d}_n": fn[:, k] for k in range(12)},
            **{f"contact_{k:02d}": fn[:, k] > 0.01 for k in range(12)}}
    return pd.DataFrame(cols)


def _estimate(shift_s: float) -> ContactEstimate:
    truth = _truth()
    fn = np.stack([np.interp(T_EST - shift_s, T_TRUE, truth[f"fn_{k:02d}_n"]) for k in range(12)], axis=1)
    state = fn > 5.0
    per_link, per_cycle = duty_factors(state, T_EST, 2.5)
    forces = ForceEstimate(T_EST, fn, np.zeros(fn.shape + (3,)), np.zeros_like(fn), np.ones(17),
                           np.zeros(len(T_EST)), "observer")
    return ContactEstimate(T_EST, NAMES, fn, state, events_table(state, T_EST, fn, NAMES), per_link,
                           per_cycle, 2.5, {}, "observer", forces)


def test_perfect_estimate_scores_one() -> None:
    s = score_estimate(_estimate(0.0), truth_from_table(_truth()))
    assert s.state_f1 == pytest.approx(1.0, abs=0.01)
    assert s.onset_f1 == 1.0 and s.n_onsets_true == 24
    assert s.median_onset_latency_s == pytest.approx(0.0, abs=0.006)
    assert s.force_rmse_n < 1.5 and s.force_corr > 0.98
    assert s.duty_error < 0.01


def test_late_estimate_has_that_latency() -> None:
    s = score_estimate(_estimate(0.03), truth_from_table(_truth()))
    assert s.onset_f1 == 1.0
    assert s.median_onset_latency_s == pytest.approx(0.03, abs=0.006)
    s_late = score_estimate(_estimate(0.08), truth_from_table(_truth()))
    assert s_late.onset_f1 == 0.0  # every onset outside +-50 ms
    # 80 ms late on each 1 s episode: 8 % of the contact time missed, 8 % extra
    assert s_late.state_f1 == pytest.approx(0.92, abs=0.01)


def test_match_onsets_is_one_to_one() -> None:
    pairs = match_onsets(np.array([1.0, 1.04]), np.array([1.02]), 0.05)
    assert len(pairs) == 1


def test_short_episode_fraction_counts_bounces() -> None:
    """Two 1 s stance phases per link plus, on four links, one 50 ms bounce: 4 of 28 whole
    episodes are short; an episode cut by the end of the log is not counted."""
    from cobra_twin.estimation.contacts.score import short_episode_fraction

    t = np.arange(0, 6.0, 0.01)
    state = np.zeros((len(t), 12), bool)
    for k in range(12):
        state[(t >= 0.5) & (t < 1.5), k] = True
        state[(t >= 3.0) & (t < 4.0), k] = True
    for k in range(4):
        state[(t >= 2.0) & (t < 2.05), k] = True
    state[t >= 5.9, 0] = True  # runs past the end
    assert short_episode_fraction(state, t) == pytest.approx(4 / 28)
    assert np.isnan(short_episode_fraction(np.zeros((10, 3), bool), t[:10]))
    assert score_estimate(_estimate(0.0), truth_from_table(_truth())).truth_short_episode_fraction == 0.0


def test_a_truth_of_one_sample_is_refused_in_one_line_and_not_scored() -> None:
    from types import SimpleNamespace

    from cobra_twin.errors import ContactError
    from cobra_twin.estimation.contacts.score import resample_truth, score_trial

    one = _truth().iloc[:1]
    with pytest.raises(ContactError, match="1 sample"):
        resample_truth(truth_from_table(one), T_EST)
    t0 = 1_700_000_000 * 10**9
    table = one.assign(t_ns=t0 + np.round(one["t_s"].to_numpy() * 1e9).astype(np.int64)).drop(columns="t_s")
    trial = SimpleNamespace(roles={"groundtruth_contacts": "/groundtruth/contacts"},
                            table=lambda role: table if role == "groundtruth_contacts"
                            else pd.DataFrame({"t_ns": [t0, t0 + 10**7]}))
    assert score_trial(trial, _estimate(0.0)) is None  # a cut truth: no score rather than a crash


def test_interval_means_are_the_rows_means() -> None:
    """Overlapping, adjacent and end-touching intervals: each the plain mean of its rows."""
    from cobra_twin.estimation.contacts.score import interval_means

    x = np.random.default_rng(0).normal(size=(20, 3))
    lo = np.array([0, 2, 3, 3, 10, 18, 19])
    hi = np.array([1, 5, 4, 9, 20, 20, 20])
    got = interval_means(x, lo, hi)
    want = np.array([x[a:b].mean(axis=0) for a, b in zip(lo, hi, strict=True)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_forces_read_by_rows_give_the_whole_arrays_interval_means() -> None:
    """Block by block, each block from the rows under it only, the interval means are the
    whole array's to the last bit: for blocks smaller than the stamps (one not dividing them),
    overlapping intervals and intervals that end at the last row (summed by the other path)."""
    from cobra_twin.estimation.contacts.score import ForceRows, blockwise_interval_means, interval_means

    rng = np.random.default_rng(3)
    m = 5000
    x = np.asfortranarray(rng.normal(100.0, 30.0, size=(m, 12)))
    lo = np.sort(rng.integers(0, m - 1, size=700)).astype(np.intp)
    hi = np.minimum(lo + rng.integers(1, 40, size=lo.size), m).astype(np.intp)
    lo[-3:], hi[-3:] = m - 20, m  # the last intervals reach the end of the rows
    reads: list[tuple[int, int]] = []

    def read(a: int, b: int) -> np.ndarray:
        reads.append((a, b))
        return np.asfortranarray(x[a:b])

    whole = interval_means(x, lo, hi)
    for block in (1, 7, 64, 700, 5000):
        reads.clear()
        got = blockwise_interval_means(ForceRows(m, read), lo, hi, block)
        assert got.shape == whole.shape and np.array_equal(got, whole), block
        assert len(reads) == -(-lo.size // block)
