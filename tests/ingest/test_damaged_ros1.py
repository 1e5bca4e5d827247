"""Issue 4, must-show 3 for ROS 1 bags: truncated, never-closed and CRC-damaged bags.

A recorder killed mid-trial leaves a ``.bag.active`` file without its index, or a bag cut
short; ingest must still read every complete chunk (``corpus_ros1`` says which).
"""

from __future__ import annotations

import functools

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from cobra_twin.errors import CobraTwinError, IngestError

from . import corpus_ros1 as r1
from .checks import assert_one_line, check_account, losses_of, lost_count, open_bytes, read_log_times

#: Default run: no shrinking (a failure is reported as generated, fast), one bug per test.
FAST = settings(max_examples=20, deadline=None, derandomize=True, database=None,
                phases=[Phase.explicit, Phase.generate], report_multiple_bugs=False,
                suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])
CUTS = st.tuples(st.integers(0, 1), st.integers(0, 2**24), st.integers(-16, 16))
FLIPS = st.lists(st.tuples(st.integers(0, 2**16), st.integers(0, 2**20), st.integers(1, 255)),
                 min_size=1, max_size=3)


@functools.lru_cache(maxsize=3)
def _seed(compression: str) -> tuple[bytes, object]:
    data = r1.seed_bag_bytes(compression)
    return data, r1.reference_account_ros1(data)


def _open(data: bytes) -> object:
    return open_bytes(data, name="trial.bag")


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
def test_seed_bag_reads_completely(compression: str) -> None:
    data, original = _seed(compression)
    assert len(r1.chunk_data_spans(data)) > 40
    trial = _open(data)
    assert not isinstance(trial, CobraTwinError), trial
    check_account(trial, original, original, exact=True)
    assert losses_of(trial) == []


@pytest.mark.parametrize("compression", ["none", "bz2", "lz4"])
def test_unindexed_bag_reads_every_message(compression: str) -> None:
    data, original = _seed(compression)
    damaged = r1.unindexed(data)
    assert damaged.account.total_readable == original.total_readable
    trial = _open(damaged.data)
    assert not isinstance(trial, CobraTwinError), f"unindexed bag refused: {trial}"
    check_account(trial, damaged.account, original, exact=False)


def _offset(data: bytes, cut: tuple[int, int, int]) -> int:
    mode, a, b = cut
    if mode == 0:
        return a % (len(data) + 1)
    bounds = r1.record_boundaries_ros1(data)
    return min(max(bounds[a % len(bounds)] + b, 0), len(data))


def _check_truncated(compression: str, cut: tuple[int, int, int]) -> None:
    data, original = _seed(compression)
    damaged = r1.truncate(data, _offset(data, cut))
    result = _open(damaged.data)
    if isinstance(result, CobraTwinError):
        assert damaged.account.total_readable == 0, (
            f"{damaged.kind}: refused although {damaged.account.total_readable} messages are "
            f"readable: {result}")
        assert isinstance(result, IngestError)
        assert_one_line(result)
        return
    check_account(result, damaged.account, original, exact=not damaged.account.truncated)


@FAST
@given(compression=st.sampled_from(["none", "bz2", "lz4"]), cut=CUTS)
def test_truncated_bag_keeps_every_readable_message(compression: str, cut: tuple[int, int, int]) -> None:
    _check_truncated(compression, cut)


@pytest.mark.slow
@SLOW
@given(compression=st.sampled_from(["none", "bz2", "lz4"]), cut=CUTS)
def test_truncated_bag_keeps_every_readable_message_many(compression: str,
                                                         cut: tuple[int, int, int]) -> None:
    _check_truncated(compression, cut)


@settings(FAST, max_examples=12)
@given(flips=FLIPS)
def test_flipped_bz2_chunk_loses_only_that_chunk(flips: list[tuple[int, int, int]]) -> None:
    """bz2 blocks carry a CRC, so a flipped byte is detected; the other chunks stay readable."""
    data, original = _seed("bz2")
    damaged = r1.flip_chunk_bytes(data, flips)
    trial = _open(damaged.data)
    assert not isinstance(trial, CobraTwinError), f"{damaged.kind}: refused: {trial}"
    check_account(trial, damaged.account, original, exact=True)



#: The seed bag (uncompressed) holds 350 messages in 62 chunks; chunk 31 holds 6 of them.
MIDDLE = 31


@pytest.mark.parametrize("indexed", [True, False], ids=["index-intact", "index-truncated"])
@pytest.mark.parametrize("how", ["field", "hlen", "op"])
@pytest.mark.parametrize("compression", ["none", "bz2"])
def test_damaged_chunk_header_mid_bag_loses_only_that_chunk(compression: str, how: str,
                                                           indexed: bool) -> None:
    """A chunk record whose header no longer parses: the reader resynchronises (on the
    index's next chunk, or by scanning) and reads every message of the other chunks."""
    data, original = _seed(compression)
    damaged = r1.damage_header(data, r1.OP_CHUNK, MIDDLE, how, indexed=indexed)
    lost = sum(len(v) for v in damaged.account.unreadable.values())
    assert original.total_readable == 350 and lost > 0
    assert damaged.account.total_readable + lost == 350
    trial = _open(damaged.data)
    assert not isinstance(trial, CobraTwinError), f"{damaged.kind}: refused: {trial}"
    check_account(trial, damaged.account, original, exact=True)
    assert sum(lost_count(trial, t) for t in original.readable) == lost
    start = r1.chunk_data_spans(data if indexed else r1.unindexed(data).data)[MIDDLE].record_start
    assert any(f"at byte {start}" in loss.reason for loss in losses_of(trial)), losses_of(trial)


def test_damaged_chunk_header_numbers() -> None:
    """The uncompressed case in numbers: chunk 31 at byte 85581 holds 6 messages; before
    the resync the reader stopped there (175 read, none counted lost)."""
    data, original = _seed("none")
    for indexed in (True, False):
        damaged = r1.damage_header(data, r1.OP_CHUNK, MIDDLE, "field", indexed=indexed)
        trial = _open(damaged.data)
        read = sum(len(read_log_times(trial, t)) for t in original.readable)
        lost = sum(lost_count(trial, t) for t in original.readable)
        assert (read, lost) == (344, 6), (indexed, read, lost)


def test_chunk_data_length_past_next_chunk_is_framed_by_the_index() -> None:
    """A chunk whose data length runs into the next chunks: the index says where it ends."""
    data, original = _seed("none")
    damaged = r1.damage_header(data, r1.OP_CHUNK, MIDDLE, "dlen")
    trial = _open(damaged.data)
    assert not isinstance(trial, CobraTwinError), f"{damaged.kind}: refused: {trial}"
    check_account(trial, damaged.account, original, exact=True)
    assert sum(lost_count(trial, t) for t in original.readable) == 6


@pytest.mark.parametrize("how", ["field", "hlen"])
def test_damaged_connection_record_in_index_section(how: str) -> None:
    """A connection record of the index section unreadable: the connection is also in the
    first chunk, so every message is read, and the chunk infos after it still count."""
    data, original = _seed("none")
    damaged = r1.damage_header(data, r1.OP_CONNECTION, 2, how)
    assert damaged.account.total_readable == 350
    trial = _open(damaged.data)
    assert not isinstance(trial, CobraTwinError), f"{damaged.kind}: refused: {trial}"
    check_account(trial, damaged.account, original, exact=True)
    assert sum(lost_count(trial, t) for t in original.readable) == 0
    assert any("skipped" in loss.reason for loss in losses_of(trial)), losses_of(trial)


def test_damaged_chunk_and_truncated_tail() -> None:
    """Resync by scanning must not hide a later truncation: a cut last chunk still salvages."""
    data, original = _seed("none")
    damaged = r1.damage_header(data, r1.OP_CHUNK, MIDDLE, "field", indexed=False)
    before = r1.unindexed(data).data
    spans = r1.chunk_data_spans(before)
    cut = (spans[-1].data_start + spans[-1].data_end) // 2
    account = r1.reference_account_ros1(before[:cut], frozenset({spans[MIDDLE].record_start}))
    assert account.total_readable > 300 and account.unreadable
    trial = _open(damaged.data[:cut])
    assert not isinstance(trial, CobraTwinError), f"{damaged.kind}, cut at {cut}: refused: {trial}"
    check_account(trial, account, original, exact=False)
    assert sum(lost_count(trial, t) for t in original.readable) == 6
    assert any("truncated" in loss.reason for loss in losses_of(trial))
