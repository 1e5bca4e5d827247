"""A read that skips roles, and the column store the read fills, give the whole read's trial.

``open_trial(skip=...)`` never makes tables of the skipped roles' topics, but the trial must be
the whole read's ``without`` them: same roles, same validation report, same other tables. The
column store (:mod:`cobra_twin.ingest.column_store`) grown from a few rows must give the tables
the per-message decoding gives.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from cobra_twin.ingest import batch, column_store, ingest, open_trial
from cobra_twin.ingest.column_store import ColumnStore
from cobra_twin.ingest.opener import _read, _type_hints
from cobra_twin.ingest.readers import open_source
from cobra_twin.ingest.topic_map import TopicMap
from cobra_twin.ingest.trial import Trial

from .checks import assert_same_read

SKIP = ("groundtruth_joint_states", "groundtruth_com")


def _same_trial(a: Trial, b: Trial) -> None:
    assert a.roles == b.roles
    assert a.topics == b.topics
    assert a.report.to_dict() == b.report.to_dict()
    assert list(a._tables) == list(b._tables)
    for topic, table in b._tables.items():
        pd.testing.assert_frame_equal(a._tables[topic], table, check_exact=True, obj=topic)


def test_a_skipped_role_gives_the_whole_reads_trial_without_it(rigid_trial: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ingest, "BLOCK", 1000)  # several reduced blocks per skipped topic
    skipped = open_trial(rigid_trial, skip=SKIP)
    whole = open_trial(rigid_trial)
    assert {whole.roles[r] for r in SKIP} <= set(whole._tables)
    _same_trial(skipped, whole.without(SKIP))
    with pytest.raises(Exception, match="groundtruth_com"):
        skipped.table("groundtruth_com")


def _second_block_off_layout(monkeypatch: pytest.MonkeyPatch, msgtype: str) -> dict[str, int]:
    """Blocks of 1000 messages, and ``msgtype``'s second block decoded message by message (its
    batch decode refused, as for a block off the type's layout); the calls per type, counted."""
    monkeypatch.setattr(ingest, "BLOCK", 1000)
    decode = batch.decode_block
    calls: dict[str, int] = {}

    def off_layout_second_block(kind: str, *args: Any) -> Any:
        calls[kind] = calls.get(kind, 0) + 1  # 1: the layout check, 2: the first block
        return None if kind == msgtype and calls[kind] == 3 else decode(kind, *args)

    monkeypatch.setattr(batch, "decode_block", off_layout_second_block)
    return calls


def test_a_skipped_topic_off_its_blocks_is_read_whole(rigid_trial: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A skipped topic whose later block is decoded message by message cannot be reduced
    exactly: ingest says so (SkipNotExact) and the opener reads the log whole instead."""
    calls = _second_block_off_layout(monkeypatch, "geometry_msgs/msg/PointStamped")
    src = open_source(rigid_trial, _type_hints(TopicMap.default()))
    try:
        with pytest.raises(ingest.SkipNotExact):
            ingest.ingest_source(src, None, frozenset({"/groundtruth/com"}))
    finally:
        src.close()
    calls.clear()
    skipped = open_trial(rigid_trial, skip=SKIP)
    calls.clear()
    whole = open_trial(rigid_trial)
    _same_trial(skipped, whole.without(SKIP))


def test_a_store_grown_from_a_few_rows_gives_the_per_message_tables(rigid_trial: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    hints = _type_hints(TopicMap.default())
    monkeypatch.setattr(ingest, "BLOCK", 700)
    monkeypatch.setattr(column_store, "FIRST_ROWS", 5)

    class Undeclared(ColumnStore):  # as if the log declared no counts: the store doubles
        def __init__(self, first: Any, expected_rows: int | None) -> None:
            super().__init__(first, None)

    monkeypatch.setattr(ingest, "ColumnStore", Undeclared)
    new = _read(rigid_trial, hints)
    monkeypatch.setattr(batch, "batchable", lambda msgtype: False)
    old = _read(rigid_trial, hints)
    assert_same_read(new, old)


def test_a_store_takes_only_blocks_of_its_columns() -> None:
    rng = np.random.default_rng(0)
    blocks = [{"t_ns": np.arange(k, k + n, dtype=np.int64), "x": rng.normal(size=n),
               "ok": rng.normal(size=n) > 0, "name": np.full(n, "a", dtype=object)}
              for k, n in ((0, 3), (3, 4), (7, 9))]
    store = ColumnStore(blocks[0], None)
    assert all(store.append(b) for b in blocks[1:])
    assert not store.append({**blocks[0], "x": blocks[0]["x"].astype(np.float32)})
    assert not store.append({"t_ns": blocks[0]["t_ns"]})
    assert store.rows == 16
    for k, col in store.columns().items():
        np.testing.assert_array_equal(col, np.concatenate([b[k] for b in blocks]))
        assert col.dtype == blocks[0][k].dtype


ASIDE = ("groundtruth_contacts", "groundtruth_head_pose")


def _same_with_aside(aside: Trial, whole: Trial) -> None:
    """``aside``'s set-aside tables read back are ``whole``'s, and the rest of it is ``whole``."""
    topics = {whole.roles[r] for r in ASIDE}
    assert set(aside._aside) == topics and not topics & set(aside._tables)
    assert [t for t in whole._tables if t not in topics] == list(aside._tables)
    for role in ASIDE:
        pd.testing.assert_frame_equal(aside.table(role), whole.table(role), check_exact=True, obj=role)
    assert aside.roles == whole.roles and aside.topics == whole.topics
    assert aside.report.to_dict() == whole.report.to_dict()
    for topic, table in whole._tables.items():
        pd.testing.assert_frame_equal(aside._tables[topic], table, check_exact=True, obj=topic)


def test_a_role_set_aside_as_it_is_read_is_the_whole_reads_table(rigid_trial: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """Tables written to their temporary files block by block as the log is decoded (never
    whole in memory) read back as the whole read's, and the trial is otherwise the whole read's
    (same roles, report, other tables; with ``skip`` as well)."""
    monkeypatch.setattr(ingest, "BLOCK", 1000)  # several spooled blocks per topic
    whole = open_trial(rigid_trial)
    _same_with_aside(open_trial(rigid_trial, aside=ASIDE), whole)
    _same_with_aside(open_trial(rigid_trial, skip=SKIP, aside=ASIDE), whole.without(SKIP))


def test_a_topic_set_aside_off_its_blocks_is_read_whole(rigid_trial: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A topic to set aside whose later block is decoded message by message cannot be spooled
    exactly: the opener reads the log whole instead, and the table is the whole read's."""
    calls = _second_block_off_layout(monkeypatch, "cobra_msgs/msg/LinkContacts")
    aside = open_trial(rigid_trial, aside=ASIDE)
    assert calls.get("cobra_msgs/msg/LinkContacts", 0) >= 3, calls
    calls.clear()
    whole = open_trial(rigid_trial)
    assert aside.roles["groundtruth_contacts"] in aside._tables
    _same_trial(aside, whole)
