"""Freed memory handed back to the system between the stages of an analysis.

A stage's temporaries (the ingest's decoded blocks, the contact fit's per-sample matrices,
the twin's per-step buffers) are freed when the stage returns, but glibc's allocator keeps
most of those pages: it raises its mmap threshold after each large free (up to 32 MB), so
later arrays come from the heap, and a heap page is returned only from the heap's top. The
process then carries every earlier stage's high-water mark under the next stage's own, and
its resident size grows with the trial's length although what it holds does not. Measured
on a 60 s trial: 56 MB given back by one trim after the analysis.
:func:`release_freed` (``malloc_trim(0)``: every free page of every arena back to the
kernel) is called where a stage's temporaries have just died; it costs a few milliseconds.

Parquet is read and written through pyarrow, whose default pool (mimalloc) keeps freed blocks
for reuse in the same way: after a 120 s trial's report 35 MB, after its recording 39 MB of
Parquet buffers already freed were still resident. :func:`release_freed` hands those back too
(``MemoryPool.release_unused``), where pyarrow is loaded.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys
from typing import Any


@functools.lru_cache(maxsize=1)
def _libc() -> Any:
    """glibc's ``malloc_trim``, or None (another C library, another system)."""
    if not sys.platform.startswith("linux"):
        return None
    name = ctypes.util.find_library("c") or "libc.so.6"
    try:
        return ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):  # musl and others have no malloc_trim
        return None


def release_freed() -> bool:
    """Give the C heap's free pages back to the kernel; True where the C library can (glibc).

    Nothing alive is touched: only memory already freed is returned (pyarrow's pool's too,
    where pyarrow is loaded). False where the C library has no ``malloc_trim``.
    """
    arrow = sys.modules.get("pyarrow")
    if arrow is not None:  # loaded by whoever read or wrote Parquet; never imported for this
        arrow.default_memory_pool().release_unused()
    trim = _libc()
    if trim is None:
        return False
    trim(0)
    return True
