"""Freed heap pages go back to the kernel between stages (``pipeline.memory``)."""

from __future__ import annotations

import sys

import pytest

from cobra_twin.pipeline.memory import _libc, release_freed


def _rss_kb() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))


@pytest.mark.skipif(not sys.platform.startswith("linux") or _libc() is None, reason="glibc malloc_trim only")
def test_release_freed_returns_the_pages_of_freed_heap_blocks() -> None:
    # 60 MB in 64 kB blocks (below glibc's mmap threshold: they come from the heap), one kept
    # at the heap's top so a plain free cannot shrink it: the freed pages stay resident until trimmed
    blocks = [bytearray(b"x" * 65536) for _ in range(960)]
    top = blocks[-1]
    del blocks
    before = _rss_kb()
    assert release_freed() is True
    after = _rss_kb()
    assert before - after > 30_000, (before, after)  # most of the 60 MB is given back
    assert top[0] == ord("x")  # what is alive is untouched
