"""Resident memory of the read stage of ``analyze``: is its peak flat in the trial's length?

For each trial (default: the gait1 rigid trials of 20, 60 and 120 s that
``benchmarks/analyze_throughput.py --lengths 20 60 120`` generates into ``--work``; pass
``--logs`` for others), a fresh interpreter pinned to one core opens the log as ``analyze``
does (:func:`cobra_twin.pipeline.analysis.open_for_analysis`: the roles no stage reads skipped)
and reports:

- ``read_peak_above_start_mb``: the peak resident memory during the read (``VmHWM``, reset
  through ``/proc/self/clear_refs`` just before it) above the RSS at its start;
- ``held_after_read_mb``: the RSS after it above the start (the trial's tables, what the later
  stages get);
- ``read_cpu_s`` beside a same-run reference on the same file and core: reading every chunk's
  bytes and decompressing them (``ref_chunks_cpu_s``, the floor of any read of the log), and
  their ratio ``read_over_ref_chunks``.

The summary holds the least-squares slope of the peak and of the held memory in MB per log
second, beside the target (0.1 MB per log s: flat).

Usage: ``python benchmarks/rss_read.py [--work DIR] [--logs LOG ...]``. The last line printed is
one JSON object.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from procmem import reset_peak, status_mb  # noqa: E402

LENGTHS_S = (20, 60, 120)
SLOPE_TARGET_MB_PER_S = 0.1




def ref_chunks_cpu_s(log: Path) -> float:
    """CPU seconds to read every chunk of ``log`` and decompress it (no message parsed)."""
    from mcap.reader import make_reader

    from cobra_twin.ingest.readers import mcap_records as rec

    t = time.process_time()
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            chunk = rec.parse_chunk(memoryview(f.read(ci.chunk_length - 9)))
            rec.decompress_chunk(chunk, check_crc=False)
    return time.process_time() - t


def child(log: Path) -> dict[str, Any]:
    """The read of one log in this fresh process."""
    os.sched_setaffinity(0, {0})
    from cobra_twin.pipeline import AnalysisConfig
    from cobra_twin.pipeline.analysis import open_for_analysis

    start = status_mb("VmRSS")
    reset_peak()
    t = time.process_time()
    trial = open_for_analysis(log, AnalysisConfig())
    cpu = time.process_time() - t
    peak, held = status_mb("VmHWM"), status_mb("VmRSS")
    log_s = max((ti.t_last_ns or 0) - (ti.t_first_ns or 0) for ti in trial.topics.values()) * 1e-9
    if trial.images is not None:
        trial.images.close()
    ref = ref_chunks_cpu_s(log)
    return {"trial": log.stem, "log_s": round(log_s, 2), "rss_start_mb": round(start, 1),
            "read_peak_above_start_mb": round(peak - start, 1), "held_after_read_mb": round(held - start, 1),
            "read_cpu_s": round(cpu, 3), "ref_chunks_cpu_s": round(ref, 3),
            "read_over_ref_chunks": round(cpu / ref, 2) if ref > 0 else None}


def slope(xs: list[float], ys: list[float]) -> float | None:
    """Least-squares slope of ys over xs (None with fewer than two points)."""
    if len(xs) < 2:
        return None
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    den = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / den if den else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path(tempfile.gettempdir()) / "cobra-twin-throughput",
                    help="where analyze_throughput.py --lengths generated its trials")
    ap.add_argument("--logs", type=Path, nargs="*", default=None, help="read these logs instead")
    ap.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child)))
        return
    logs = args.logs or [args.work / f"thr_gait1_rigid_{n}s.mcap" for n in LENGTHS_S]
    missing = [str(p) for p in logs if not p.exists()]
    if missing:
        raise SystemExit(f"no such log(s) {missing}: run benchmarks/analyze_throughput.py --lengths 20 60 120 first")
    rows = []
    for log in logs:
        out = subprocess.run([sys.executable, __file__, "--child", str(log)], check=True,
                             capture_output=True, text=True).stdout
        rows.append(json.loads(out.strip().splitlines()[-1]))
        r = rows[-1]
        print(f"{r['trial']:28s} {r['log_s']:7.1f} s  peak +{r['read_peak_above_start_mb']:6.1f} MB  "
              f"held +{r['held_after_read_mb']:6.1f} MB  cpu {r['read_cpu_s']:6.3f} s "
              f"({r['read_over_ref_chunks']}x the chunk read)")
    xs = [r["log_s"] for r in rows]
    peak_slope = slope(xs, [r["read_peak_above_start_mb"] for r in rows])
    held_slope = slope(xs, [r["held_after_read_mb"] for r in rows])
    print(json.dumps({"trials": rows,
                      "read_peak_slope_mb_per_log_s": None if peak_slope is None else round(peak_slope, 3),
                      "held_after_read_slope_mb_per_log_s": None if held_slope is None else round(held_slope, 3),
                      "slope_target_mb_per_log_s": SLOPE_TARGET_MB_PER_S}))


if __name__ == "__main__":
    main()
