"""Chunks read by their message indexes (``McapSource.message_blocks``) give what reading them
record by record gives: the same tables, image references, losses, notes and statistics,
on the seed logs, on damaged ones and on real MCAP files; and an index that does not
describe its chunk is not trusted."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from cobra_twin.ingest.ingest import Ingested, ingest_source
from cobra_twin.ingest.readers import RawBlock
from cobra_twin.ingest.readers import mcap_records as rec
from cobra_twin.ingest.readers.mcap import McapSource
from cobra_twin.ingest.readers.mcap_index import indexed_chunk
from cobra_twin.ingest.readers.rosbag2 import Rosbag2Source

from . import corpus


class _RecordByRecord:
    """The source without its ``message_blocks``: ingest walks every record."""

    def __init__(self, src: Any) -> None:
        self._src = src

    def __getattr__(self, name: str) -> Any:
        if name == "message_blocks":
            raise AttributeError(name)
        return getattr(self._src, name)


def _both(path: Path) -> tuple[Ingested, Ingested]:
    a, b = McapSource(path), McapSource(path)
    try:
        return ingest_source(_RecordByRecord(a)), ingest_source(b)  # type: ignore[arg-type]
    finally:
        a.close()
        b.close()


def _assert_same(a: Ingested, b: Ingested) -> None:
    assert list(a.tables) == list(b.tables)
    for topic in a.tables:
        pd.testing.assert_frame_equal(a.tables[topic], b.tables[topic], check_exact=True)
    assert list(a.images) == list(b.images)
    for topic in a.images:
        pd.testing.assert_frame_equal(a.images[topic].refs, b.images[topic].refs, check_exact=True)
    assert [tuple(x) for x in a.losses] == [tuple(x) for x in b.losses]
    assert (a.notes, a.stats, a.topic_types, a.metadata) == (b.notes, b.stats, b.topic_types, b.metadata)


def test_the_seed_log_is_read_by_its_indexes_and_gives_the_same_result(
        seed: tuple[bytes, corpus.Account], tmp_path: Path) -> None:
    path = tmp_path / "seed.mcap"
    path.write_bytes(seed[0])
    src = McapSource(path)
    kinds = [type(m).__name__ for m in src.message_blocks()]
    src.close()
    assert "RawBlock" in kinds, "no chunk of a clean log was taken by its index"
    _assert_same(*_both(path))


DAMAGES = {
    "truncated": lambda b: corpus.truncate(b, len(b) * 2 // 3),
    "flipped chunk bytes": lambda b: corpus.flip_chunk_bytes(b, [(1, 40, 0x5A), (3, 7, 0xFF)]),
    "flipped record header": lambda b: corpus.flip_record_header(b, 2, 0, 0xFF),
    "removed schema": lambda b: corpus.remove_schema(b, corpus.IMU_TYPE),
    "empty topic": lambda b: corpus.empty_topic(b, "/camera/imu"),
    "dropped messages": lambda b: corpus.drop_messages(b, "/joint_states", 10, 40),
    "renamed topic": lambda b: corpus.rename_topic(b, "/camera/imu", "/imu/data"),
}


@pytest.mark.parametrize("kind", sorted(DAMAGES))
def test_a_damaged_log_gives_the_same_result_either_way(kind: str, seed: tuple[bytes, corpus.Account],
                                                        tmp_path: Path) -> None:
    path = DAMAGES[kind](seed[0]).write(tmp_path / "damaged.mcap")
    _assert_same(*_both(path))


def test_a_ros2_bag_folder_of_mcap_files_gives_the_same_result_either_way(data_dir: Path) -> None:
    folder = data_dir / "rosbag2_resources" / "mcap" / "cdr_test"
    a, b = Rosbag2Source(folder), Rosbag2Source(folder)
    try:
        assert "RawBlock" in {type(m).__name__ for m in a.message_blocks()}
        a.close()
        a = Rosbag2Source(folder)
        _assert_same(ingest_source(_RecordByRecord(a)), ingest_source(b))  # type: ignore[arg-type]
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("name", ["evo/nav2_turtlebot.mcap",
                                  "rosbag2_resources/mcap/cdr_test/cdr_test_0.mcap",
                                  "rosbag2_resources/mcap/bag_with_topics_and_service_events/"
                                  "bag_with_topics_and_service_events.mcap"])
def test_real_mcap_files_give_the_same_result_either_way(name: str, data_dir: Path) -> None:
    _assert_same(*_both(data_dir / name))


def _first_chunk(data: bytes) -> tuple[bytes | memoryview, dict[int, Any]]:
    """The decompressed records of the first chunk holding two channels, and the message
    index that follows it."""
    pos = 8
    while True:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == rec.OP_CHUNK:
            body = memoryview(data)[pos + 9 : pos + 9 + length]
            records = rec.decompress_chunk(rec.parse_chunk(body))
            index: dict[int, Any] = {}
            p = pos + 9 + length
            while struct.unpack_from("<B", data, p)[0] == rec.OP_MESSAGE_INDEX:
                n = struct.unpack_from("<Q", data, p + 1)[0]
                cid, offsets = rec.parse_message_index_offsets(memoryview(data)[p + 9 : p + 9 + n])
                index[cid] = offsets
                p += 9 + n
            if sum(len(v) > 0 for v in index.values()) >= 2:
                return records, index
        pos += 9 + length


def test_an_index_that_does_not_describe_its_chunk_is_not_used(seed: tuple[bytes, corpus.Account]) -> None:
    records, index = _first_chunk(seed[0])
    laid = indexed_chunk(records, index)
    assert laid is not None
    n_indexed = sum(len(v) for v in index.values())
    assert sum(len(r.log_t_ns) for r in laid.runs) == n_indexed
    busiest = max(index, key=lambda c: len(index[c]))
    missing_one = {**index, busiest: index[busiest][1:]}
    assert indexed_chunk(records, missing_one) is None, "a message outside the index went unnoticed"
    shifted = {**index, busiest: index[busiest] + 1}
    assert indexed_chunk(records, shifted) is None, "offsets that are not record starts were trusted"
    swapped = dict(index)
    a, b = sorted(c for c in index if len(index[c]))[:2]
    swapped[a], swapped[b] = index[b], index[a]
    assert indexed_chunk(records, swapped) is None, "records of another channel were trusted"


def test_a_block_message_is_the_record_walk_message(seed: tuple[bytes, corpus.Account], tmp_path: Path) -> None:
    path = tmp_path / "seed.mcap"
    path.write_bytes(seed[0])
    src = McapSource(path)
    walked = [(m.channel_id, m.log_t_ns, bytes(m.data), m.ref) for m in src.messages()]
    src.close()
    src = McapSource(path)
    from_blocks = []
    for m in src.message_blocks():
        ms = [m.message(k) for k in range(len(m.log_t_ns))] if isinstance(m, RawBlock) else [m]
        from_blocks += [(x.channel_id, x.log_t_ns, bytes(x.data), x.ref) for x in ms]
    src.close()
    assert sorted(walked, key=lambda r: r[3]) == sorted(from_blocks, key=lambda r: r[3])
    assert np.all(np.diff([r[3][1] for r in walked if r[3][0] == walked[0][3][0]]) > 0)
