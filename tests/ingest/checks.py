"""Checks shared by the ingest tests: seed logs, ingest adapters, the account of a damaged file."""

from __future__ import annotations

import dataclasses
import functools
import json
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd
import pytest

from cobra_twin.errors import CobraTwinError

from . import corpus

#: ../shared/data relative to the project root (issue 4, data/README.md); read-only.
DATA_DIR = Path(__file__).parents[2].parent / "shared" / "data"

#: Columns ingest's tables carry for the seed's types, in the order of corpus._values.
IMU_COLUMNS = ("ax_mps2", "ay_mps2", "az_mps2", "wx_radps", "wy_radps", "wz_radps")
JOINT_COLUMNS = tuple(
    [f"q_{k:02d}_rad" for k in range(1, 12)]
    + [f"dq_{k:02d}_radps" for k in range(1, 12)]
    + [f"i_{k:02d}_a" for k in range(1, 12)]
)
VALUE_COLUMNS = {corpus.IMU_TOPIC: IMU_COLUMNS, corpus.AUX_TOPIC: IMU_COLUMNS,
                 corpus.JOINT_TOPIC: JOINT_COLUMNS}


def ingest_api() -> Any:
    """``cobra_twin.ingest`` once it provides ``open_trial``; the test is skipped before."""
    try:
        from cobra_twin import ingest
    except ImportError as err:  # pragma: no cover - depends on the other helper's progress
        pytest.skip(f"cobra_twin.ingest not importable yet: {err}")
    if not hasattr(ingest, "open_trial"):
        pytest.skip("cobra_twin.ingest.open_trial does not exist yet")
    return ingest


@functools.lru_cache(maxsize=4)
def seed_bytes(compression: str = "zstd") -> bytes:
    """The valid seed log (corpus.SeedSpec with this chunk compression), as bytes."""
    with tempfile.TemporaryDirectory(prefix="cobra-corpus-") as tmp:
        path = corpus.write_seed_log(Path(tmp) / "seed.mcap", corpus.SeedSpec(compression=compression))
        return path.read_bytes()


@functools.lru_cache(maxsize=4)
def seed_account(compression: str = "zstd") -> corpus.Account:
    """Reference account of the undamaged seed: the original messages."""
    return corpus.reference_account(seed_bytes(compression))


def open_bytes(data: bytes, *, require: Sequence[str] = (), name: str = "trial.mcap") -> Any:
    """Write ``data`` to a fresh temporary file and ``open_trial`` it (no cache).

    Returns the Trial, or the CobraTwinError ingest raised. Any other exception propagates
    (a crash: the test fails with its traceback).
    """
    ingest = ingest_api()
    with tempfile.TemporaryDirectory(prefix="cobra-corpus-") as tmp:
        path = Path(tmp) / name
        path.write_bytes(data)
        try:
            trial = ingest.open_trial(path, require=tuple(require), cache_dir=None)
            _materialise(trial)
        except CobraTwinError as err:
            return err
    return trial


def _materialise(trial: Any) -> None:
    """Touch every table while the file still exists (lazy Trials read on demand)."""
    for topic in list(trial.topics):
        try:
            trial.topic_table(topic)
        except CobraTwinError:
            pass


def assert_one_line(err: BaseException, *needles: str) -> None:
    """A CobraTwinError message fit for the CLI: one non-empty line naming the problem."""
    msg = str(err)
    assert isinstance(err, CobraTwinError), f"{type(err).__name__}: {msg}"
    assert msg.strip(), "empty error message"
    assert "\n" not in msg.strip(), f"multi-line error message: {msg!r}"
    assert "Traceback" not in msg
    for needle in needles:
        assert needle.lower() in msg.lower(), f"{needle!r} not named in {msg!r}"


def losses_of(trial: Any, topic: str | None = None) -> list[Any]:
    """``trial.report.losses`` (all, or those of one topic)."""
    losses = list(trial.report.losses)
    return losses if topic is None else [loss for loss in losses if loss.topic == topic]


def lost_count(trial: Any, topic: str) -> int:
    """Messages of ``topic`` the report says were lost (counts of -1, 'unknown', not summed)."""
    return sum(int(loss.count) for loss in losses_of(trial, topic) if int(loss.count) >= 0)


def topic_frame(trial: Any, topic: str) -> pd.DataFrame | None:
    """Ingest's table for ``topic`` (None when ingest does not list the topic)."""
    if topic not in trial.topics:
        return None
    try:
        return trial.topic_table(topic)
    except CobraTwinError:  # no table: nothing of it was read (check_account then judges)
        return None


def read_log_times(trial: Any, topic: str) -> set[int]:
    """Log times of the messages of ``topic`` that ingest read."""
    frame = topic_frame(trial, topic)
    if frame is None or len(frame) == 0:
        return set()
    assert "log_t_ns" in frame.columns, f"{topic}: table has no log_t_ns column"
    return {int(v) for v in frame["log_t_ns"].to_numpy()}


def check_values(frame: pd.DataFrame, topic: str, original: corpus.Account,
                 log_times: Iterable[int]) -> None:
    """Every row ingest read carries the original message's stamp and values, bit for bit."""
    ref = original.readable[topic]
    rows = frame.set_index("log_t_ns")
    keys = sorted(set(log_times))
    if not keys:
        return
    got_t = rows.loc[keys, "t_ns"].to_numpy(dtype=np.int64)
    want_t = np.array([ref[k].t_ns for k in keys], dtype=np.int64)
    np.testing.assert_array_equal(got_t, want_t, err_msg=f"{topic}: header stamps differ")
    cols = VALUE_COLUMNS.get(topic)
    if cols:
        got = rows.loc[keys, list(cols)].to_numpy(dtype=float)
        want = np.array([ref[k].values for k in keys], dtype=float)
        np.testing.assert_array_equal(got, want, err_msg=f"{topic}: values differ from the original")


def check_account(trial: Any, damaged: corpus.Account, original: corpus.Account, *,
                  exact: bool) -> None:
    """Hold a Trial to the reference account of the damaged file.

    - every message the reference reads, ingest reads (readable messages are never lost);
    - ingest reads nothing that was not in the original, with the original values;
    - read + reported lost == original count per topic (``exact``: the file still says how
      many there were), or <= it (truncated: the cut-off part cannot be counted);
    - where messages are missing, the report has a loss for them, and its time range
      covers the missing log times (exact case).
    """
    json.dumps(trial.report.to_dict())  # the --json report must serialise, damage or not
    for loss in losses_of(trial):
        assert isinstance(loss.topic, str) and loss.topic, loss
        assert isinstance(loss.count, int) and loss.count >= -1, loss
        assert isinstance(loss.reason, str) and loss.reason.strip() and "\n" not in loss.reason, loss
        if loss.t_first_ns is not None and loss.t_last_ns is not None:
            assert loss.t_first_ns <= loss.t_last_ns, loss
    tol_ns = 2_000_000
    n_read = 0
    for topic, orig in original.readable.items():
        read = read_log_times(trial, topic)
        n_read += len(read)
        ref = set(damaged.readable.get(topic, {}))
        missing_readable = sorted(ref - read)
        assert not missing_readable, (
            f"{topic}: ingest lost {len(missing_readable)} readable messages, "
            f"first log times {missing_readable[:3]}")
        invented = sorted(read - set(orig))
        assert not invented, f"{topic}: {len(invented)} messages not in the original: {invented[:3]}"
        frame = topic_frame(trial, topic)
        if read:
            check_values(frame, topic, original, read)
        lost = lost_count(trial, topic)
        if exact:
            assert len(read) + lost == len(orig), (
                f"{topic}: read {len(read)} + reported lost {lost} != {len(orig)} in the file")
        else:
            assert len(read) + lost <= len(orig), (
                f"{topic}: read {len(read)} + reported lost {lost} > {len(orig)} ever written")
        gone = sorted(set(orig) - read)
        if gone and exact:
            spans = [(loss.t_first_ns, loss.t_last_ns) for loss in losses_of(trial, topic)
                     if loss.t_first_ns is not None and loss.t_last_ns is not None]
            assert spans, f"{topic}: {len(gone)} messages lost but no loss with a time range"
            for t in gone:
                assert any(a - tol_ns <= t <= b + tol_ns for a, b in spans), (
                    f"{topic}: lost message at {t} outside every reported loss range {spans}")
    n_written = sum(len(v) for v in original.readable.values())
    if n_read < n_written or (damaged.truncated and damaged.total_readable < n_written):
        assert losses_of(trial), (
            f"{n_written - n_read} messages missing (file truncated: {damaged.truncated}) "
            "but the report lists no loss")


def intended(original: corpus.Account, damaged: corpus.Account) -> corpus.Account:
    """What the damaged file was written to hold: its readable messages, and for the
    unreadable ones the seed's values (a rewrite may change which messages exist)."""
    merged = {}
    for topic in set(damaged.readable) | set(damaged.unreadable):
        rows = dict(damaged.readable.get(topic, {}))
        for log_t in damaged.unreadable.get(topic, ()):
            rows[log_t] = original.readable[topic][log_t]
        merged[topic] = MappingProxyType(rows)
    return dataclasses.replace(damaged, readable=MappingProxyType(merged),
                               unreadable=MappingProxyType({}))


def trial_of(result: object, what: str) -> Any:
    """The Trial, failing the test if ingest refused a log that has readable messages."""
    assert not isinstance(result, CobraTwinError), f"{what}: ingest refused a readable log: {result}"
    return result


def open_semantic(damaged: corpus.Damaged) -> Any:
    """Open a re-written (semantically damaged) log and hold it to its exact account."""
    trial = trial_of(open_bytes(damaged.data), damaged.kind)
    check_account(trial, damaged.account, intended(seed_account("zstd"), damaged.account), exact=True)
    return trial


def assert_same_read(new: Any, old: Any, *, losses: bool = False) -> None:
    """Two reads of one log (``ingest.opener._read`` results) give the same tables, exactly, and
    the same stream statistics (and, with ``losses``, the same account of what was lost)."""
    assert list(old.tables) == list(new.tables)
    for topic, table in old.tables.items():
        pd.testing.assert_frame_equal(new.tables[topic], table, check_exact=True, obj=topic)
    assert {k: v.to_dict() for k, v in new.stats.items()} == {k: v.to_dict() for k, v in old.stats.items()}
    if losses:
        assert new.losses == old.losses
