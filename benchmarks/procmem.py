"""The process's own memory for the benchmarks, from the kernel: ``/proc/self/status`` and
``/proc/self/clear_refs`` (Linux). Imports nothing beyond the standard library, so that a
benchmark child can read its memory before and around the imports it measures.
"""

from __future__ import annotations


def status_mb(field: str) -> float:
    """A memory line of ``/proc/self/status`` in MB (``VmRSS``: resident now; ``VmHWM``: its
    peak since the start or the last :func:`reset_peak`); NaN where there is no such line."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def reset_peak() -> bool:
    """Start ``VmHWM`` again from the resident size now; False where the kernel does not allow
    it (the peak then stays the run's so far)."""
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as f:
            f.write("5")
    except OSError:
        return False
    return True
